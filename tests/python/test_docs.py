"""docs/python.md runs as written: its Python blocks, in order, in one namespace, from the
repository's root; where a block is followed by a ```text block, that is what it prints. The plot
is skipped where matplotlib is not installed, as the doc says."""

import contextlib
import io
import os
import re
import unittest

from support import SOURCE_DIR, TempDir

FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", flags=re.S | re.M)


def blocks(path):
    """(python code, expected output or None) in the order of the doc."""
    with open(path) as f:
        text = f.read()
    found = [(m.group(1), m.group(2), m.start(), m.end()) for m in FENCE.finditer(text)]
    out = []
    for k, (lang, body, _, end) in enumerate(found):
        if lang != "python":
            continue
        expected = None
        if k + 1 < len(found) and found[k + 1][0] == "text" and found[k + 1][2] == end + 1:
            expected = found[k + 1][1]
        out.append((body, expected))
    return out


class DocsTest(unittest.TestCase):
    def test_docs_python_md_runs_and_prints_what_it_shows(self):
        doc = os.path.join(SOURCE_DIR, "docs", "python.md")
        found = blocks(doc)
        self.assertGreaterEqual(len(found), 5)
        self.assertGreaterEqual(sum(1 for _, expected in found if expected is not None), 4)
        here = os.getcwd()
        namespace = {"__name__": "docs_python_md"}
        with TempDir() as out:
            os.chdir(SOURCE_DIR)
            try:
                for k, (code, expected) in enumerate(found):
                    code = code.replace('"quarter_car.png"', repr(os.path.join(out, "quarter_car.png")))
                    printed = io.StringIO()
                    with contextlib.redirect_stdout(printed):
                        exec(compile(code, f"{doc}, Python block {k + 1}", "exec"), namespace)
                    if expected is not None:
                        self.assertEqual(printed.getvalue(), expected, f"Python block {k + 1}")
            finally:
                os.chdir(here)


if __name__ == "__main__":
    unittest.main()
