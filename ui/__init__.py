"""The sidebar panel and menus over the operators (issue 3 brings them).

Nothing is registered yet; the functions exist so that the extension's
``register()`` has the same shape now as when the panel lands.
"""


def register():
    pass


def unregister():
    pass
