"""The kernel layout of walls, shared by every wall kind and by the motions.

A wall is one row of geometry (NG numbers) in the frame of the world: a point (3), a direction
(3: a plane's unit normal, a cylinder's unit axis) and the kind's scalars. Motions move the point
and turn the direction (:mod:`dem.walls.motion`); the kinds read the rows
(:mod:`dem.walls.plane`, :mod:`dem.walls.cylinder`).
"""
#: kind ids (the kernels' ``wkind`` array)
PLANE, CYLINDER = 0, 1
#: geometry row: a point (3), a unit direction (3), the kind's scalars
G_P, G_D, G_R, G_SIDE = 0, 3, 6, 7
NG = 8
