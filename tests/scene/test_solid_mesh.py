"""Imported 3D meshes (``kind = "mesh"`` on a tetrahedral file): the shipped ``bored_block.msh``
loads with its parts, planar faces, outward normals and inside test right against the geometry
it was made from (a block [0, 2]^2 x [0, 1] less a bore of radius 0.4 about (1, 1)); its nodes
keep the contracts of generated nodes; and a mesh that is not a solid with named boundary
surfaces is refused before any solve, naming the part or the group and what to do."""

import importlib.util
import itertools
import textwrap
from pathlib import Path

import meshio
import numpy as np
import pytest

import dtmgen.scenes
from dtmgen.cli import main
from dtmgen.runtime.nodes import generate_nodes
from dtmgen.scene import SceneError, load_scene, scene_from_toml
from dtmgen.scene.domains import MeshDomain, SolidMesh, mesh_domain
from dtmgen.scene.domains.triangles import closest_on_triangles

ROOT = Path(__file__).resolve().parents[2]

RADIUS = 0.4
#: The bore's triangles (about 24 around) lie within this of the true cylinder (measured: 4.5e-3;
#: R (1 - cos 7.5 deg) = 3.4e-3 for 24 equal chords).
SAGITTA = 5e-3


@pytest.fixture(scope="module")
def block():
    return load_scene("bored_block").domain


def _radial(points):
    """The solid's outward normal on the bore: towards the axis."""
    n = np.zeros_like(points)
    n[:, :2] = 1.0 - points[:, :2]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_the_shipped_mesh_loads_with_its_parts_and_planar_faces(block):
    assert isinstance(block, SolidMesh) and block.dimension == 3
    assert block.parts == ("wall", "bottom", "top", "bore")
    assert [float(v) for pair in block.bounds for v in pair] == [0, 2, 0, 2, 0, 1]
    assert block.is_planar("top") and block.face("top") == (2, 1)
    assert block.is_planar("bottom") and block.face("bottom") == (2, -1)
    assert not block.is_planar("wall")  # four faces, four normals
    assert not block.is_planar("bore")
    assert block.describe()["kind"] == "mesh" and len(block.describe()["sha256"]) == 64


def test_normals_are_outward_against_the_geometry(block):
    walls = np.array([[0, 0.5, 0.5], [2, 1.5, 0.3], [0.7, 0, 0.2], [1.3, 2, 0.9]])
    assert np.allclose(block.normals("wall", walls), [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]])
    # every triangle's own normal faces away from the solid: on the bore towards the axis
    surface = block.surface
    bore = surface.part == block.parts.index("bore")
    centroids = surface.corners[bore].mean(axis=1)
    assert np.all(np.einsum("nd,nd->n", surface.face_normal[bore], _radial(centroids)) > 0.99)
    # the interpolated normals, at points of the bore (its rims included), within 3e-3 of the cylinder's
    t = np.linspace(0, 2 * np.pi, 97)[:-1]
    z = np.linspace(0, 1, 11)
    T, Z = np.meshgrid(t, z)
    points = np.stack([1 + RADIUS * np.cos(T.ravel()), 1 + RADIUS * np.sin(T.ravel()), Z.ravel()], axis=1)
    assert np.all(block.on_part("bore", points, SAGITTA))
    n = block.normals("bore", points)
    assert np.allclose(np.linalg.norm(n, axis=1), 1)
    assert np.max(np.linalg.norm(n - _radial(points), axis=1)) < 3e-3


def test_inside_test_against_the_geometry(block):
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.2, -0.2, -0.2], [2.2, 2.2, 1.2], (40_000, 3))
    r = np.hypot(points[:, 0] - 1, points[:, 1] - 1)
    exact = np.all((points >= 0) & (points <= [2, 2, 1]), axis=1) & (r > RADIUS)
    clear = np.abs(r - RADIUS) > SAGITTA  # the faceted bore decides the points closer than that
    inside = block.contains(points, 0.0)
    assert np.array_equal(inside[clear], exact[clear])
    # within tol of a face counts as inside; a point outside by more does not
    assert block.contains(np.array([[1.0, 0.2, 1 + 1e-10], [1.0, 0.2, 1 + 1e-6]]), 1e-9).tolist() == [True, False]


def test_closest_point_on_triangles_against_brute_force():
    rng = np.random.default_rng(0)
    a, b, c = (rng.normal(size=(200, 3)) for _ in range(3))
    p = 2 * rng.normal(size=(200, 3))
    bary = closest_on_triangles(p, a, b, c)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    assert np.all(bary >= -1e-12) and np.allclose(bary.sum(axis=1), 1)
    s = np.linspace(0, 1, 121)
    S, T = np.meshgrid(s, s)
    keep = (S + T <= 1).ravel()
    u, v = S.ravel()[keep], T.ravel()[keep]
    grid = a[:, None] + u[None, :, None] * (b - a)[:, None] + v[None, :, None] * (c - a)[:, None]
    brute = np.linalg.norm(grid - p[:, None], axis=2).min(axis=1)
    assert np.all(np.linalg.norm(q - p, axis=1) <= brute + 1e-12)
    assert np.all(np.linalg.norm(q - p, axis=1) >= brute - 1e-2)  # the grid's step bounds its own error


def test_generated_nodes_keep_the_contracts(block):
    scene = load_scene("bored_block")
    nodes = generate_nodes(scene, 0.2, seed=0)
    again = generate_nodes(scene, 0.2, seed=0)
    assert np.array_equal(nodes.points, again.points)  # deterministic for a seed
    assert all(np.any(nodes.part == k) for k in range(len(block.parts)))
    assert np.all(block.contains(nodes.points, 1e-9))
    corners = np.array(list(itertools.product([0, 2], [0, 2], [0, 1])), dtype=float)
    assert np.min(np.linalg.norm(nodes.points[:, None] - corners[None], axis=2), axis=0).max() < 1e-12
    for k, part in enumerate(block.parts):
        on = nodes.part == k
        assert np.all(block.on_part(part, nodes.points[on], 1e-9)), part
        assert np.allclose(np.linalg.norm(nodes.normals[on], axis=1), 1)
    top = nodes.part == block.parts.index("top")
    assert np.allclose(nodes.normals[top], [0, 0, 1])
    # the rims of the bore carry its condition (the latest entry), with its own normal
    bore = nodes.part == block.parts.index("bore")
    rim = bore & (np.abs(nodes.points[:, 2] - 1) < 1e-12)
    assert rim.sum() >= 12 and np.max(np.abs(nodes.normals[rim][:, 2])) < 3e-3
    separation = np.sort(np.linalg.norm(nodes.points[:, None] - nodes.points[None], axis=2), axis=1)[:, 1]
    assert separation.min() > 0.9 * 0.2


@pytest.mark.slow
def test_dtmgen_nodes_prints_the_parts_and_quality(capsys):
    assert main(["nodes", "bored_block", "--spacing", "0.25"]) == 0
    out = capsys.readouterr().out
    for word in ("wall", "bottom", "top", "bore", "interior", "mesh ratio", "packing density"):
        assert word in out, out


# -- bad 3D meshes ------------------------------------------------------------------------------
CUBE = np.array(list(itertools.product([0.0, 1.0], repeat=3)))[:, ::-1]  # vertex i: x = bit 0, y = bit 1, z = bit 2


def _cube_tets() -> np.ndarray:
    """The unit cube in six tetrahedra (Freudenthal: a path 0 -> 7 along the axes each)."""
    out = []
    for order in itertools.permutations(range(3)):
        path, v = [0], 0
        for axis in order:
            v |= 1 << axis
            path.append(v)
        out.append(path)
    return np.array(out)


def _faces(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The boundary triangles of tetrahedra, and the interior ones."""
    faces = np.sort(np.concatenate([np.delete(tets, i, axis=1) for i in range(4)]), axis=1)
    keys, count = np.unique(faces, axis=0, return_counts=True)
    return keys[count == 1], keys[count == 2]


def _write(path, triangles, tags, names, tets=True, volume="tetra"):
    cells, physical = [], []
    if len(triangles):
        cells.append(("triangle", np.asarray(triangles)))
        physical.append(np.asarray(tags))
    if tets:
        data = _cube_tets() if volume == "tetra" else np.arange(8)[None, [0, 1, 3, 2, 4, 5, 7, 6]]
        cells.append((volume, data))
        physical.append(np.full(len(data), 99))
    field = {name: np.array([tag, 2]) for tag, name in names.items()}
    field["solid"] = np.array([99, 3])
    mesh = meshio.Mesh(
        CUBE, cells, cell_data={"gmsh:physical": physical, "gmsh:geometrical": physical}, field_data=field
    )
    meshio.write(path, mesh, file_format="gmsh22", binary=False)


def _scene(file: str) -> str:
    return textwrap.dedent(
        f"""
        name = "solid"
        coordinates = ["x", "y", "z"]
        fields = ["u"]
        equations = ["diff(u, x, 2) + diff(u, y, 2) + diff(u, z, 2) = 0"]
        [domain]
        kind = "mesh"
        file = "{file}"
        [[boundary]]
        where = "all"
        kind = "dirichlet"
        field = "u"
        value = "x"
        """
    )


def _groups(boundary: np.ndarray) -> np.ndarray:
    """Tag 1 ("bottom") for the triangles on z = 0, tag 2 ("sides") for the rest."""
    return np.where(np.all(CUBE[boundary][:, :, 2] == 0, axis=1), 1, 2)


def test_a_good_cube_loads_and_its_normals_face_out(tmp_path):
    boundary, _ = _faces(_cube_tets())
    _write(tmp_path / "cube.msh", boundary, _groups(boundary), {1: "bottom", 2: "sides"})
    cube = scene_from_toml(_scene("cube.msh"), folder=tmp_path).domain
    assert cube.parts == ("bottom", "sides") and cube.face("bottom") == (2, -1)
    centroid = cube.surface.corners.mean(axis=1)
    assert np.all(np.einsum("nd,nd->n", cube.surface.face_normal, centroid - 0.5) > 0)
    assert len(cube.surface.corner_vertices) == 8 and len(cube.surface.curves) == 12
    with pytest.raises(SceneError, match="SolidMesh"):
        MeshDomain(tmp_path / "cube.msh")
    assert isinstance(mesh_domain(tmp_path / "cube.msh"), SolidMesh)


@pytest.mark.parametrize(
    "case, words",
    [
        ("no_tetra", ["holds no tetrahedra", "Physical Volume"]),
        ("hexahedra", ["hexahedron", "mesh the volume with tetrahedra"]),
        ("no_groups", ["names no boundary parts", "Physical Surface"]),
        ("empty_group", ["'lid'", "holds no triangles"]),
        ("unnamed_face", ["lie in no physical surface group", "Physical Surface"]),
        ("stray_triangle", ["part 'sides'", "is no face of any tetrahedron"]),
        ("inner_triangle", ["part 'sides'", "inside the solid"]),
        ("two_parts", ["lies in two parts", "'bottom'", "'sides'"]),
    ],
)
def test_bad_3d_meshes_are_refused_by_name(tmp_path, capsys, case, words):
    boundary, inner = _faces(_cube_tets())
    tags = _groups(boundary)
    names = {1: "bottom", 2: "sides"}
    kwargs = {}
    if case == "no_tetra":
        kwargs["tets"] = False
    elif case == "hexahedra":
        kwargs["volume"] = "hexahedron"
    elif case == "no_groups":
        boundary, tags, names = boundary[:0], tags[:0], {}
    elif case == "empty_group":
        names[3] = "lid"
    elif case == "unnamed_face":
        boundary, tags = boundary[1:], tags[1:]
    elif case == "stray_triangle":
        boundary, tags = np.vstack([boundary, [[0, 3, 5]]]), np.append(tags, 2)
    elif case == "inner_triangle":
        boundary, tags = np.vstack([boundary, inner[:1]]), np.append(tags, 2)
    elif case == "two_parts":
        bottom = np.flatnonzero(tags == 1)[0]
        boundary, tags = np.vstack([boundary, boundary[bottom]]), np.append(tags, 2)
    _write(tmp_path / "bad.msh", boundary, tags, names, **kwargs)
    (tmp_path / "bad.toml").write_text(_scene("bad.msh"))
    assert main(["nodes", str(tmp_path / "bad.toml"), "--spacing", "0.25"]) == 2
    err = capsys.readouterr().err
    assert "domain" in err and "file" in err, err
    for word in words:
        assert word in err, err


def test_the_shipped_mesh_is_what_the_tool_writes(tmp_path):
    """``tools/make_bored_block_mesh.py`` remakes the shipped file byte for byte (gmsh, the bench
    extra; the tool names the gmsh version that made it), and the file stays small."""
    shipped = Path(dtmgen.scenes.__file__).parent / "bored_block.msh"
    assert shipped.stat().st_size < 300_000
    pytest.importorskip("gmsh")
    spec = importlib.util.spec_from_file_location("make_mesh", ROOT / "tools" / "make_bored_block_mesh.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    made = tool.main(tmp_path / "remade.msh")
    assert made.read_bytes() == shipped.read_bytes()
