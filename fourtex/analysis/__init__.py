"""Reports that measure accuracy against time: compare, bump compare, approximate, spectrum views and reconstruction."""
