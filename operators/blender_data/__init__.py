"""What the add-on reads from and writes to Blender data, apart from the
operators that decide when: an object's points and its results (point
attributes, the ``SharpFeatures`` vertex group, the summary), edge marks,
the viewport display (a Geometry Nodes modifier and its node group), and
the feature-lines objects. Main thread only; no operator classes here.
"""
