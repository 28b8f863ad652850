"""Let a sea follow what it depends on after every ``mi.traverse(...).update()``.

A projected grid is built for a camera, and ``ocean_water``'s real-time reflection maps
for a camera, a boat and a sun -- objects that are not children of the sea, so Mitsuba's
``SceneParameters.update()`` never tells the sea when they change (it notifies an
object's first parent only), and in which order it notifies siblings depends on the
order the parameters were written.  Nor can the sea look at them while a kernel is being
recorded (their values cannot be read then).

:func:`install` wraps ``mitsuba.SceneParameters.update`` once: after the wrapped update
has notified every object, each object of the traversal that has a
``sync_after_update()`` method is asked to compare what it depends on (plain values,
read now that everything is evaluated) and to rebuild itself; one that changed its
geometry returns the names of its changed parameters, which are then updated through
the same ``SceneParameters`` (so the scene rebuilds its acceleration structure).
Nothing else changes: a traversal without such objects behaves exactly as before.
"""
from __future__ import annotations

__all__ = ["install", "installed"]

_MARK = "_mi_gems_follow"


def installed() -> bool:
    import mitsuba as mi
    return getattr(mi.SceneParameters.update, _MARK, False)


def install() -> None:
    """Wrap ``mitsuba.SceneParameters.update`` (idempotent)."""
    import mitsuba as mi
    if installed():
        return
    original = mi.SceneParameters.update

    def update(self, values=None):
        out = original(self, values)
        dirty = False
        for node in list(self.hierarchy):
            sync = getattr(node, "sync_after_update", None)
            if not callable(sync):
                continue
            changed = sync() or ()
            for name in changed:
                for key, (_, _, owner, _) in self.properties.items():
                    if owner is node and (key == name or key.endswith("." + name)):
                        self.set_dirty(key)
                        dirty = True
        if dirty:
            out = out + original(self)
        return out

    update.__doc__ = original.__doc__
    setattr(update, _MARK, True)
    mi.SceneParameters.update = update
