"""The model layer: rigid-body geometry, the DH robot, the camera and the model files.

Nothing here knows of modes, laws or engines (docs/design.md, "The house")."""
