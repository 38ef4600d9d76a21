"""Writing baked values into a mesh's FLOAT_COLOR attribute, and nothing else.

FLOAT_COLOR (not BYTE_COLOR, which clamps at 1), written with one ``foreach_set``. The
attribute becomes the active and the render color so the viewport shows it.
"""
from __future__ import annotations

import numpy as np

#: Names with a meaning to Blender: a bake must never replace them.
BUILTIN_NAMES = {
    "position", "material_index", "sharp_face", "sharp_edge", "crease_vert", "crease_edge",
    "bevel_weight_vert", "bevel_weight_edge", "custom_normal", "normal", "id", "radius",
}


def name_problem(mesh, name: str) -> str | None:
    """Why ``name`` cannot be used on ``mesh`` (None if it can)."""
    if not name.strip():
        return "The attribute name is empty"
    if name.startswith("."):
        return f"Attribute name '{name}' is reserved (names starting with '.' are Blender's)"
    if name in BUILTIN_NAMES:
        return f"Attribute name '{name}' is one of Blender's built-in attributes; choose another"
    if name in mesh.uv_layers:
        return f"Mesh '{mesh.name}' has a UV map named '{name}'; choose another attribute name"
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.is_required or attr.is_internal):
        return f"Mesh '{mesh.name}': attribute '{name}' is required by Blender; choose another"
    return None


def point_mean(corner_vert: np.ndarray, n_vertices: int, values: np.ndarray) -> np.ndarray:
    """(V,3) mean of the corner values (C,3) of each vertex; 0 for vertices without corners."""
    count = np.bincount(corner_vert, minlength=n_vertices).astype(np.float64)
    sums = np.zeros((n_vertices, values.shape[1]), dtype=np.float64)
    np.add.at(sums, corner_vert, values)
    return sums / np.maximum(count, 1.0)[:, None]


def write(mesh, name: str, domain: str, rgb: np.ndarray) -> str | None:
    """Store rgb (n,3) linear values, alpha 1, in ``mesh``'s FLOAT_COLOR attribute ``name`` on
    ``domain`` ('CORNER'|'POINT'). An attribute of that name with another type or domain is
    replaced; the returned text says so (None otherwise)."""
    note = None
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.data_type != 'FLOAT_COLOR' or attr.domain != domain):
        note = (f"Mesh '{mesh.name}': replaced its {attr.data_type} attribute '{name}' on the "
                f"{attr.domain} domain by a FLOAT_COLOR {domain} attribute")
        mesh.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.color_attributes.new(name, 'FLOAT_COLOR', domain)
    if len(attr.data) != len(rgb):
        raise ValueError(f"Mesh '{mesh.name}': {len(rgb)} values for {len(attr.data)} "
                         f"{domain.lower()} elements")
    rgba = np.ones((len(rgb), 4), dtype=np.float32)
    rgba[:, :3] = rgb
    attr.data.foreach_set("color", rgba.ravel())
    colors = mesh.color_attributes
    colors.active_color = colors[name]
    colors.render_color_index = colors.find(name)
    mesh.update_tag()
    return note
