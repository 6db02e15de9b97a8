"""Deprecated alias of :mod:`rr_env.cli` (the command-line helpers' public home), kept for one release."""

from rr_env.cli import Parser, finite_float, float_in, image_suffixes, int_in, output_dir, output_file

__all__ = ["Parser", "finite_float", "float_in", "int_in", "output_file", "output_dir", "image_suffixes"]
