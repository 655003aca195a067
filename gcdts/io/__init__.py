"""File formats: PLY and OBJ meshes read and written exactly (vertex order kept); the dataset's
images (PNG views and index maps, depth EXRs) in :mod:`gcdts.io.images`."""

from gcdts.io.obj import ObjMesh, read_obj, write_obj
from gcdts.io.ply import PlyMesh, read_ply, write_ply

__all__ = ["ObjMesh", "PlyMesh", "read_obj", "read_ply", "write_obj", "write_ply"]
