"""The training command keeps the commands' contract (docs/reliability.md) without the rl extra: bad input
is exit 2 with one line naming the flag, before anything is written."""

import pytest

from snake_mj import learn


@pytest.mark.parametrize("args, flag", [(["--timesteps", "0"], "--timesteps"), (["--num-envs", "-1"], "--num-envs")])
def test_bad_numbers_are_refused_before_anything_is_written(tmp_path, capsys, args, flag):
    out = tmp_path / "policy"
    with pytest.raises(SystemExit) as exc:
        learn.main(["--out", str(out), *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0]
    assert not out.exists()


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    out = tmp_path / "a-file"
    out.write_text("kept")
    with pytest.raises(SystemExit) as exc:
        learn.main(["--out", str(out)])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err
    assert out.read_text() == "kept"
