"""Reports that measure accuracy against time: compare suites, approximate, spectrum views and reconstruction.

The compare suites below register themselves (and their row tables) when imported; a
new suite joins by being added to the first list, a module that only adds rows
(``register_rows``) to the second (docs/architecture.md, "Adding compare rows or a suite").
"""

from fourtex.analysis import bump_compare, compare, dof_compare, gl_rows, texture_compare  # noqa: F401  (suites)  # noqa: F401  (rows of the suites, the public face)
