"""The sidebar panel and the menu entries over the operators."""

import bpy

from . import panel


def register():
    for cls in panel.classes:
        bpy.utils.register_class(cls)
    for menu, draw in panel.MENUS:
        getattr(bpy.types, menu).append(draw)


def unregister():
    for menu, draw in reversed(panel.MENUS):
        getattr(bpy.types, menu).remove(draw)
    for cls in reversed(panel.classes):
        bpy.utils.unregister_class(cls)
