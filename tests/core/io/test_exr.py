"""EXR I/O round trips (the density maps of thesis §5.2 are stored this way)."""
import numpy as np
import pytest

from core.io.exr import ExrError, read_exr, write_exr


def test_round_trip_keeps_float32_values_and_row_order(tmp_path):
    rng = np.random.default_rng(3)
    m = rng.uniform(0, 400, (7, 5)).astype(np.float32)
    ids = np.arange(35, dtype=np.float32).reshape(7, 5)
    path = tmp_path / "d.exr"
    write_exr(path, {"M": m, "lesion_id": ids})
    back = read_exr(path)
    assert set(back) == {"M", "lesion_id"}
    assert back["M"].dtype == np.float32
    np.testing.assert_array_equal(back["M"], m)
    assert back["lesion_id"][0, 0] == 0 and back["lesion_id"][6, 4] == 34  # row 0 stays the top row


def test_half_precision_is_close(tmp_path):
    m = np.full((4, 4), 60.0, np.float32)
    m[1, 2] = 123.4
    write_exr(tmp_path / "h.exr", {"M": m}, half=True)
    back = read_exr(tmp_path / "h.exr")["M"]
    assert abs(back[1, 2] - 123.4) < 0.1 and back[0, 0] == 60.0


def test_bad_inputs_have_clear_messages(tmp_path):
    with pytest.raises(ExrError, match="does not exist"):
        read_exr(tmp_path / "missing.exr")
    with pytest.raises(ExrError, match="one shape"):
        write_exr(tmp_path / "x.exr", {"M": np.zeros((2, 2)), "N": np.zeros((3, 2))})
    with pytest.raises(ExrError, match="folder"):
        write_exr(tmp_path / "no" / "x.exr", {"M": np.zeros((2, 2))})
    (tmp_path / "junk.exr").write_bytes(b"not an exr")
    with pytest.raises(ExrError, match="cannot read"):
        read_exr(tmp_path / "junk.exr")


@pytest.mark.parametrize("shape", [(1, 1), (64, 64), (65, 130), (200, 77)])
@pytest.mark.parametrize("half", [False, True])
def test_tiled_zip_keeps_every_bit_on_edge_tiles(tmp_path, shape, half):
    """Partial edge tiles, NaN, -0.0 and integer ids come back bit for bit."""
    rng = np.random.default_rng(5)
    flat = np.full(shape, 60.0, np.float32)
    flat[shape[0] // 2, shape[1] // 3] = 1800.0          # one lesion texel
    noise = rng.uniform(-1, 1, shape).astype(np.float32)
    noise[0, 0], noise[-1, -1] = np.nan, -0.0
    ids = np.zeros(shape, np.int32)
    ids[-1, 0] = 7
    chans = {"M": flat, "Y": flat, "lesion_id": ids, "A": noise}
    write_exr(tmp_path / "t.exr", chans, half=half)
    back = read_exr(tmp_path / "t.exr")
    dt = np.float16 if half else np.float32
    for name, arr in chans.items():
        assert back[name].tobytes() == arr.astype(dt).astype(np.float32).tobytes(), name


def test_constant_tiles_cost_almost_nothing(tmp_path):
    """A density map that is M_d away from one small lesion writes ~1 kB per 64² tile at most
    (a noisy map of the same size is > 50 times larger): the cost follows the lesion area."""
    m = np.full((1024, 1024), 60.0, np.float32)
    m[500:540, 300:340] = np.linspace(60, 900, 1600, dtype=np.float32).reshape(40, 40)
    write_exr(tmp_path / "flat.exr", {"M": m})
    noisy = np.random.default_rng(0).uniform(0, 1, m.shape).astype(np.float32)
    write_exr(tmp_path / "noisy.exr", {"M": noisy})
    flat_size = (tmp_path / "flat.exr").stat().st_size
    assert flat_size < 256 * 1024
    assert (tmp_path / "noisy.exr").stat().st_size > 50 * flat_size
    np.testing.assert_array_equal(read_exr(tmp_path / "flat.exr")["M"], m)


@pytest.mark.parametrize("half", [False, True])
def test_tiled_maps_write_the_same_file_as_their_dense_arrays(tmp_path, half):
    """Channels held as tiles over a constant (the pipeline's density, id and mask maps) are
    written from their held tiles only: the file is byte for byte the dense arrays' file,
    held tiles that are constant, -0.0 in a held tile and partial edge tiles included."""
    from core.surface.tiles import TiledMap

    shape = (200, 130)                                   # 4 × 3 tiles, partial at both edges
    M = TiledMap(shape, np.float32, fill=60.0)
    M[10:20, 5:9] = np.arange(40, dtype=np.float32).reshape(10, 4)   # tile (0, 0)
    M[150:200, 120:130] = 700.0                           # edge tile (2, 1), one value
    M[130:140, 100:110] = -0.0                            # tile (2, 1) too, -0.0 bits
    ids = TiledMap(shape, np.int32, fill=0)
    ids[70:72, 64:128] = 3                                # tile (1, 1), another channel
    ids[192:200, 0:64] = 0                                # held, equal to the fill
    mask = TiledMap(shape, bool, fill=False)
    mask[199:200, 129:130] = True                         # the last texel (edge tile (3, 2))
    chans = {"M": M, "lesion_id": ids, "mask": mask}
    write_exr(tmp_path / "tiled.exr", chans, half=half)
    write_exr(tmp_path / "dense.exr", {k: np.asarray(v) for k, v in chans.items()}, half=half)
    assert (tmp_path / "tiled.exr").read_bytes() == (tmp_path / "dense.exr").read_bytes()
    back = read_exr(tmp_path / "tiled.exr")
    assert back["mask"][199, 129] == 1.0 and back["lesion_id"][71, 100] == 3.0


def test_other_compressions_still_round_trip(tmp_path):
    m = np.random.default_rng(2).uniform(0, 400, (33, 17)).astype(np.float32)
    for comp in ("PIZ", "NO"):
        write_exr(tmp_path / f"{comp}.exr", {"M": m}, compression=comp)
        np.testing.assert_array_equal(read_exr(tmp_path / f"{comp}.exr")["M"], m)
    with pytest.raises(ExrError, match="unknown EXR compression"):
        write_exr(tmp_path / "x.exr", {"M": m}, compression="FANCY")
