//! ParaView VTU + PVD writer (to be written).
