"""The installed Python package imports from the prefix and derives a model (run by run.cmake)."""
import os
import sys

import bondgraph

site = os.path.realpath(sys.argv[1])
assert os.path.realpath(bondgraph.__file__).startswith(site + os.sep), (bondgraph.__file__, site)
rlc = bondgraph.loads("bondgraph 1\nSe V = 1\n1 loop\nR R = 2 [Ohm]\nI L = 1 [H]\nC C = 0.25 [F]\n"
                      "bond V -> loop -> R\nbond loop -> L\nbond loop -> C\n", name="rlc.bg")
A = rlc.equations().A
assert A.tolist() == [[-2.0, -4.0], [1.0, 0.0]], A
print("bondgraph", bondgraph.__version__, "from", os.path.dirname(bondgraph.__file__))
