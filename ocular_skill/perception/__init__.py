"""The pure perception core: numpy in, numpy out, no py_trees and no ROS.

Skeleton conventions and hand selection (``skeleton``), the LEARN / RECOGNISE gesture (``gesture``), the 3D box
and 2D crop around the hand (``roi``), ORB + colour (``features2d``) and PFH / FPFH (``features3d``) descriptors,
matching against the learned views (``match2d``, ``match3d``), the vote over the last frames (``vote``), the
timed multi-view learning cycle (``learning``) and the per-frame chain that ties them together (``pipeline``).
Importing this package is cheap; OpenCV and Open3D load with the modules that use them.
"""
