"""wzbench.wave: WAVE-style dataset generation in the paper's annotation schema (docs/dataset.md).

    schema    constants (9 conditions, boundary types, ranges), cubic fit / eval, schema validation
    camera    pinhole model of the front camera, analytic ray-box occlusion
    annotate  SceneGeometry.from_layout(layout); annotate(scene, pose, camera, option_id, depth=...)
    anchors   the 38 BF++ anchors and per-entity targets (lateral offset, visibility, range)
    replay    seeded ego poses along a trajectory option (lateral offset, heading noise, speed)
    generate  the frame plan, workers, resumable writing, splits and manifest (`wzbench wave generate`)
    overlay   annotation pictures over the camera image and a LiDAR bird's-eye view (`wzbench wave overlay`)
    dataset   PyTorch Dataset over our frames or the paper's released layout (images/ + annotations/)
"""
