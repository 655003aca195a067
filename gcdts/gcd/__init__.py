"""GarmentCodeData sample folders: meshes, segmentation, exact 2D coordinates, bodies."""

from gcdts.gcd.body import (Body, check_body, find_body_mesh, read_body, read_measurements,
                            read_sample_body)
from gcdts.gcd.sample import EdgeChain, GcdSample, read_sample, spec_path_of

__all__ = ["Body", "EdgeChain", "check_body", "GcdSample", "find_body_mesh", "read_body", "read_measurements",
           "read_sample", "read_sample_body", "spec_path_of"]
