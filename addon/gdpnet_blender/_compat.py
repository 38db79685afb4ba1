"""The Blender API differences the add-on meets, behind one set of helpers (bpy only).

Supported: Blender 3.4 to 5.0. Each helper picks its way by testing for the feature
(``hasattr``), never by version number:

* Actions. Blender 4.4 made Actions *layered*: F-curves live in a channelbag of a keyframe
  strip of a layer, one channelbag per *slot*, and a slot says which kind of datablock it
  animates (``Action.slots``, ``ActionKeyframeStrip.channelbag(slot)``). 4.4 and 4.5 keep
  the flat ``Action.fcurves`` / ``groups`` / ``id_root`` as a proxy for the first slot;
  5.0 removed them. Older Actions are flat (``Action.fcurves``, ``id_root``).
  ``fcurve_owner`` returns what holds the F-curves (a channelbag or the Action itself),
  so that writing and reading go through ``.fcurves`` / ``.groups`` either way.
* The sequencer: ``SequenceEditor.strips`` / ``strips_all`` since 4.4 (``sequences`` /
  ``sequences_all`` before; removed in 5.0). Sound strips need Blender's audio library
  (Audaspace); some builds have none (PyPI's bpy 4.2): ``has_audio``.
* New shape keys start at value 1.0 in 5.0 (0.0 before): the bake sets every value it means.
"""
from __future__ import annotations

import bpy


def is_layered(action) -> bool:
    """True for an Action with slots and layers (Blender 4.4+)."""
    return hasattr(action, "slots") and hasattr(action, "layers")


def new_action(name, id_type="KEY", slot_name=None):
    """A new Action for one datablock of ``id_type`` (e.g. 'KEY', 'OBJECT'):
    returns (action, slot); slot is None where Actions have no slots."""
    action = bpy.data.actions.new(name)
    if is_layered(action):
        slot = action.slots.new(id_type=id_type, name=slot_name or name)
        return action, slot
    action.id_root = id_type
    return action, None


def _channelbag(action, slot, ensure):
    """The channelbag of ``slot`` in the Action's first keyframe strip (made if ``ensure``)."""
    try:
        from bpy_extras.anim_utils import action_ensure_channelbag_for_slot
    except ImportError:  # 4.4 / 4.5 have the data model, not yet this helper
        action_ensure_channelbag_for_slot = None
    if ensure and action_ensure_channelbag_for_slot is not None:
        return action_ensure_channelbag_for_slot(action, slot)
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    if not ensure:
        return None
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


def fcurve_owner(action, slot=None, ensure=True):
    """What holds the F-curves of ``slot`` (default: the Action's first slot): a channelbag
    on layered Actions, the Action itself on flat ones. Both have ``.fcurves`` and
    ``.groups``. None when a layered Action has no such channelbag and ``ensure`` is False."""
    if not is_layered(action):
        return action
    if slot is None:
        if not len(action.slots):
            return None
        slot = action.slots[0]
    return _channelbag(action, slot, ensure)


def fcurves(action) -> list:
    """Every F-curve of an Action (all slots, in order)."""
    if not is_layered(action):
        return list(action.fcurves)
    out = []
    for layer in action.layers:
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", ()):
                out += list(bag.fcurves)
    return out


def new_fcurve(owner, data_path, index=0, group=None):
    """A new F-curve in ``owner`` (from fcurve_owner), in the group named ``group``."""
    fc = owner.fcurves.new(data_path, index=index)
    if group:
        grp = owner.groups.get(group) or owner.groups.new(group)
        fc.group = grp
    return fc


def id_types(action) -> tuple:
    """The kinds of datablock an Action is for: its slots' target types, or its id_root."""
    if is_layered(action):
        return tuple(s.target_id_type for s in action.slots)
    return (action.id_root,)


def assigned_fcurves(anim_data) -> list:
    """The F-curves that animate a datablock through its active Action (and slot)."""
    action = anim_data.action if anim_data is not None else None
    if action is None:
        return []
    if not is_layered(action):
        return list(action.fcurves)
    bag = _channelbag(action, anim_data.action_slot, False) if anim_data.action_slot else None
    return list(bag.fcurves) if bag is not None else []


def nla_strip(track, name, start, action, slot=None):
    """An NLA strip on ``track`` playing ``action`` (through ``slot`` where there are slots)."""
    strip = track.strips.new(name, int(start), action)
    if slot is not None:
        strip.action_slot = slot
    return strip


def has_audio() -> bool:
    """True where this Blender can load sounds (built with Audaspace)."""
    return bool(getattr(bpy.app.build_options, "audaspace", True))


def strips(scene):
    """The scene's top-level sequencer strips (None without a sequence editor)."""
    se = scene.sequence_editor
    if se is None:
        return None
    return se.strips if hasattr(se, "strips") else se.sequences


def strips_all(scene):
    """Every sequencer strip of the scene, in meta strips too."""
    se = scene.sequence_editor
    if se is None:
        return []
    return se.strips_all if hasattr(se, "strips_all") else se.sequences_all
