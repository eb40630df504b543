// Single-notched bar of Urata & Li (2018), section 3.4, in millimetres (load with scale 1e-3).
// Bar 3 x 0.1 x 1 (X x Y x Z); notch cut into the face Z = 0, centred at X = 1.5, following
// x = 1.5 +- (0.8/(2 pi)) arccos(2z/0.6 - 1), 0 <= z <= 0.6, tip at (1.5, 0.6). With
// theta = arccos(2z/0.6 - 1) in [0, pi] the curve is x = 1.5 +- 0.8 theta/(2 pi),
// z = 0.3 (1 + cos theta); each side is a spline through n + 1 points on it.
// Regenerate: gmsh -3 -format msh41 -setnumber h 0.083 notched-bar.geo -o notched-bar-coarse.msh && gmsh -3 -format msh41 -setnumber h 0.0566 notched-bar.geo -o notched-bar-fine.msh
// Mesh size h (mm), settable with -setnumber h VALUE.
DefineConstant[ h = 0.1 ];

lx = 3; ly = 0.1; lz = 1;     // bar
lw = 0.8; lh = 0.6;           // notch mouth width and depth
x0 = lx / 2;
n = 40;                       // spline points per notch side, tip excluded

// Profile in the plane Y = 0, extruded along +Y.
Point(1) = {0, 0, 0};
Point(2) = {x0 - lw / 2, 0, 0};      // left mouth corner
Point(3) = {x0, 0, lh};              // notch tip
Point(4) = {x0 + lw / 2, 0, 0};      // right mouth corner
Point(5) = {lx, 0, 0};
Point(6) = {lx, 0, lz};
Point(7) = {0, 0, lz};

// Left flank: from the mouth (theta = pi) to the tip (theta = 0).
left[] = {2};
For i In {1 : n - 1}
  t = Pi * (n - i) / n;
  p = newp;
  Point(p) = {x0 - lw * t / (2 * Pi), 0, lh / 2 * (1 + Cos(t))};
  left[] += {p};
EndFor
left[] += {3};
// Right flank: from the tip (theta = 0) to the mouth (theta = pi).
right[] = {3};
For i In {1 : n - 1}
  t = Pi * i / n;
  p = newp;
  Point(p) = {x0 + lw * t / (2 * Pi), 0, lh / 2 * (1 + Cos(t))};
  right[] += {p};
EndFor
right[] += {4};

Line(1) = {1, 2};
Spline(2) = left[];
Spline(3) = right[];
Line(4) = {4, 5};
Line(5) = {5, 6};
Line(6) = {6, 7};
Line(7) = {7, 1};
Curve Loop(1) = {1, 2, 3, 4, 5, 6, 7};
Plane Surface(1) = {1};

ext[] = Extrude {0, ly, 0} { Surface{1}; };
// ext[0]: top (Y = ly), ext[1]: volume, ext[2..8]: lateral faces from curves 1..7.
Physical Surface("ymin") = {1};
Physical Surface("ymax") = {ext[0]};
Physical Surface("zmin") = {ext[2], ext[5]};
Physical Surface("notch") = {ext[3], ext[4]};
Physical Surface("xmax") = {ext[6]};
Physical Surface("zmax") = {ext[7]};
Physical Surface("xmin") = {ext[8]};
Physical Volume("bar") = {ext[1]};

Mesh.MeshSizeMin = h;
Mesh.MeshSizeMax = h;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
