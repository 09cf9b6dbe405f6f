"""Foxglove views of a dive: the scene of its course, a live WebSocket server and the layouts.

The scene and frame messages go into every episode log (:mod:`hil.logs.scene_schemas`); the live
server (:mod:`hil.foxglove.live`, the ``foxglove-sdk`` package, imported only when used) is one more
sink of the same messages. See docs/foxglove.md.
"""
