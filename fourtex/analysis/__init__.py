"""Reports that measure accuracy against time: compare suites, approximate, spectrum views and reconstruction.

The compare suites below register themselves when imported; a new suite joins by being
added to this list (docs/architecture.md, "Adding compare rows or a suite").
"""

from fourtex.analysis import bump_compare, compare, dof_compare, gl_rows, spline_rows  # noqa: F401
