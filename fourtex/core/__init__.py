"""The vocabulary every layer shares: the error type, constants, MIP level sizes, argument checks and registries."""
