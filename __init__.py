"""Sharp Features: a Blender extension that finds the sharp edges and corners
of point clouds and meshes from the vertex positions alone (Weber, Hahmann &
Hagen, SMI 2010).

The detector lives in ``core/`` (numpy + scipy, no bpy); ``operators/`` and
``ui/`` are the Blender layers over it.
"""

_modules = []


def register():
    from . import operators, ui
    _modules[:] = [operators, ui]
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
    _modules.clear()
