"""Reports that measure accuracy against time: compare suites, approximate, spectrum views and reconstruction.

The compare suites below register themselves (and their row tables) when imported; a
new suite joins by being added to the first list, a module that only adds rows
(``register_rows``) to the second (docs/architecture.md, "Adding compare rows or a suite").
"""

# The suites first: each registers its row table, which the row modules of the second list add to.
from fourtex.analysis import bump_compare, dof_compare, texture_compare  # noqa: F401

# isort: split
from fourtex.analysis import compare, gl_rows, spline_rows  # noqa: F401
