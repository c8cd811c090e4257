"""The glb files: the writer and reader (``glb``), the extras codec (``codec``),
what a file holds (``summary``) and the JSON Schema of our extras (``schema/``)."""
