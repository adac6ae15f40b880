"""File formats: one reader and one writer of each (issue #14).

Conventions for every module here:

* meshes are vertices ``(n, 3) float64`` and faces ``(m, 3) int32`` (:func:`arrays.check_mesh`
  checks and converts), in foldgen's frame: metres, +Z up (:mod:`.axes` says how each file
  format stores it);
* images are arrays in file order, **row 0 at the top**, as images are stored (textures and the
  bake flip them to row 0 at v = 0 themselves).

Modules: :mod:`.arrays` (the mesh check), :mod:`.axes` (up axes), :mod:`.ply`, :mod:`.obj`
(+ MTL), :mod:`.gltf` (GLB writer), :mod:`.glb_read` (reading the bake's GLB back),
:mod:`.meshes` (reading any mesh file into raw arrays), :mod:`.png`, :mod:`.images` (image
headers and size guard, EXR, decoding any texture), :mod:`.messages` (what a reader says about
a bad file). They import nothing of foldgen but :mod:`foldgen.errors`, so every stage can use
them; the heavy libraries (trimesh, OpenEXR, Pillow, pypng) are imported when a file is read or
written, not with the package.
"""
