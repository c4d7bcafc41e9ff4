"""The body as limbtrack models it: models by name or file (:mod:`limbtrack.body.model`), their
specs and the edits to them (:mod:`limbtrack.body.spec`), generated chains and trees
(:mod:`limbtrack.body.chains`), the frames, sensor orientations and quaternions of a model in a
pose (:mod:`limbtrack.body.orientation`), and the lab's axes (:mod:`limbtrack.body.lab`).
"""
