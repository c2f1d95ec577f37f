"""The offline pipeline on one texture in memory: spectrum, harsh pyramid, box pyramid and frequency sets."""
