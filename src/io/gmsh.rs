//! Gmsh `.msh` 4.1 import (to be written).
