"""The glb files: the container and accessors every reader uses (``container``),
vertex quantization (``quantize``), the baked writer and reader (``glb``), the
instanced writer (``instanced``), the extras codec (``codec``), what a file holds
(``summary``) and the JSON Schema of our extras (``schema/``)."""
