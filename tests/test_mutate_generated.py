"""The mechanical generator of C mutants (scripts/mutate_generated.py): what it mutates and what not."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import mutate_generated as mg  # noqa: E402

SAMPLE = '''#include <math.h>
#define LIMIT 3   // no mutant in a preprocessor line
/* a comment with a < b and 2 - 1 */
static double f(const double* p, int n) {
  // a < b in a comment
  const char* s = "x < 1";
  if (n <= 2 && p[0] != 0.0) return -p[1];
  double y = p[n - 1] + 2.5 * (p[0] - 1);
  return y > 0 ? y : -y;
}
'''


def _mutated(text, m):
    _, line, start, end, old, new = m
    lines = text.splitlines(keepends=True)
    lines[line - 1] = lines[line - 1][:start] + new + lines[line - 1][end:]
    return "".join(lines)


def test_every_site_of_every_class_and_nothing_in_comments_strings_or_directives():
    ms = mg.c_mutants("sample.c", SAMPLE)
    kinds = {m[0].split(":")[2] for m in ms}
    assert kinds == {"cmp", "num", "idx", "bin", "neg"}
    assert {m[1] for m in ms} == {7, 8, 9}                      # the code lines only
    whats = {(m[1], m[4], m[5]) for m in ms}
    assert {(7, "<=", "<"), (7, "<=", ">"), (7, "!=", "=="), (9, ">", ">="), (9, ">", "<=")} <= whats
    assert {(7, "2", "3"), (7, "0.0", "1.0"), (8, "2.5", "5.0"), (8, "1", "0")} <= whats
    assert {(7, "[1]", "[1 + 1]"), (8, "[n - 1]", "[n - 1 + 1]"), (8, "+", "-"), (8, "-", "+")} <= whats
    assert (7, "-", "") in whats and (9, "-", "") in whats        # the unary minus dropped
    for m in ms:                                                 # each changes exactly one line
        diff = [a != b for a, b in zip(SAMPLE.splitlines(), _mutated(SAMPLE, m).splitlines())]
        assert sum(diff) == 1 and diff.index(True) + 1 == m[1]
    assert len({m[0] for m in ms}) == len(ms)                    # the ids name them one to one


def test_the_kernels_have_mutants_of_every_class():
    for module in mg.C_SOURCES:
        ms = mg.c_mutants(module)
        assert {m[0].split(":")[2] for m in ms} == {"cmp", "num", "idx", "bin", "neg"}, module
