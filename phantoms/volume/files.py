"""Reading image volumes: NIfTI (nibabel), DICOM series (pydicom), ``.npy`` and HDF5.

Every reader returns a :class:`RawVolume` (a 3D array in its stored dtype and,
when the file has one, the voxel-to-mm affine) or raises
:class:`phantoms.SceneError` with one line naming the file, the reader that was
tried and the fix. nibabel and pydicom are imported only when a file needs them.

Array axes are always (x, y, z) of the grid: NIfTI and ``.npy``/HDF5 arrays are
taken as stored (index ``[i, j, k]`` -> affine -> grid mm); a DICOM series is
stacked as SCUS stacks it: rows along x, slices (in file order) along y,
columns along z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phantoms.errors import SceneError

NIFTI_SUFFIXES = (".nii", ".nii.gz")
NPY_SUFFIXES = (".npy",)
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf")


@dataclass(frozen=True, eq=False)
class RawVolume:
    """A volume as read from disk.

    Attributes
    ----------
    data : (nx, ny, nz) ndarray
        Voxel values in the stored dtype, indexed ``[x, y, z]``.
    affine : (4, 4) ndarray or None
        Voxel index (centre) -> grid mm, when the file carries a placement.
    spacing_mm : (3,) ndarray or None
        Voxel size along the array axes (DICOM), when known but not an affine.
    reader : str
        Which reader produced it (``nibabel``, ``pydicom``, ``numpy``, ``h5py``).
    path : str
        File or folder read.
    """

    data: np.ndarray
    affine: np.ndarray | None
    spacing_mm: np.ndarray | None
    reader: str
    path: str


def format_of(path: Path) -> str:
    """``nifti``, ``dicom``, ``npy`` or ``hdf5`` from a path (a folder is a DICOM series)."""
    name = path.name.lower()
    if path.is_dir():
        return "dicom"
    if name.endswith(NIFTI_SUFFIXES):
        return "nifti"
    if name.endswith(NPY_SUFFIXES):
        return "npy"
    if name.endswith(HDF5_SUFFIXES):
        return "hdf5"
    if name.endswith((".dcm", ".dicom")):
        return "dicom"
    return "unknown"


def _fail(message: str, field: str | None, source: str | None) -> SceneError:
    return SceneError(message, field, source)


def _need(module: str, package: str, path: Path, field, source):
    try:
        return __import__(module)
    except ImportError:
        raise _fail(
            f"reading {path.name} needs {module} (Debian: apt install {package}, "
            f"or pip install {module})", field, source,
        ) from None


def read_volume(path, field: str | None = None, source: str | None = None,
                dataset: str | None = None) -> RawVolume:
    """Read a 3D volume from a NIfTI file, a DICOM folder, a ``.npy`` or an HDF5 file.

    Parameters
    ----------
    path : str or Path
        File (``.nii``, ``.nii.gz``, ``.npy``, ``.h5``/``.hdf5``) or a folder of
        DICOM files (one per slice).
    field, source : str, optional
        Scene field and scene file, for messages.
    dataset : str, optional
        HDF5 dataset name (default: the file's only 3D dataset).

    Returns
    -------
    RawVolume

    Raises
    ------
    phantoms.SceneError
        Missing or unreadable file (naming the reader tried), not 3D.
    """
    path = Path(path)
    if not path.exists():
        reader = {"nifti": "NIfTI, nibabel", "npy": "numpy", "hdf5": "HDF5, h5py",
                  "dicom": "DICOM, pydicom"}.get(format_of(path))
        tried = f" (to be read as {reader})" if reader else ""
        raise _fail(f"file not found: {path}{tried}", field, source)
    kind = format_of(path)
    if kind == "unknown":
        raise _fail(
            f"cannot tell the format of {path.name}: use .nii/.nii.gz (NIfTI), .npy, "
            ".h5/.hdf5 or a folder of DICOM files", field, source,
        )
    reader = {"nifti": _read_nifti, "npy": _read_npy, "hdf5": _read_hdf5,
              "dicom": _read_dicom_folder}[kind]
    raw = reader(path, field, source, dataset) if kind == "hdf5" else reader(path, field, source)
    data = raw.data
    if data.ndim == 4 and data.shape[3] == 1:
        data = data[..., 0]
    if data.ndim != 3 or min(data.shape) < 1:
        raise _fail(f"{path.name} holds a {data.ndim}D array of shape {data.shape}, "
                    "not a 3D volume", field, source)
    return RawVolume(data, raw.affine, raw.spacing_mm, raw.reader, raw.path)


def _read_nifti(path: Path, field, source) -> RawVolume:
    nib = _need("nibabel", "python3-nibabel", path, field, source)
    try:
        img = nib.load(str(path))
        proxy = img.dataobj
        slope = getattr(proxy, "slope", 1.0)
        inter = getattr(proxy, "inter", 0.0)
        if slope in (1.0, None) and inter in (0.0, None):
            data = np.asarray(proxy)  # stored dtype, no float scaling of labels
        else:
            data = np.asarray(img.get_fdata(dtype=np.float32))
        affine = np.asarray(img.affine, float)
    except Exception as exc:  # nibabel raises many types for broken files
        raise _fail(f"cannot read {path.name} with nibabel: {exc}", field, source) from None
    return RawVolume(data, affine, None, "nibabel", str(path))


def _read_npy(path: Path, field, source) -> RawVolume:
    try:
        data = np.load(str(path), allow_pickle=False)
    except Exception as exc:
        raise _fail(f"cannot read {path.name} with numpy.load: {exc}", field, source) from None
    return RawVolume(data, None, None, "numpy", str(path))


def _read_hdf5(path: Path, field, source, dataset: str | None) -> RawVolume:
    h5py = _need("h5py", "python3-h5py", path, field, source)
    try:
        with h5py.File(str(path), "r") as h5:
            if dataset is None:
                names = []
                h5.visititems(lambda n, o: names.append(n)
                              if isinstance(o, h5py.Dataset) and o.ndim in (3, 4) else None)
                if len(names) != 1:
                    raise _fail(
                        f"{path.name} holds {len(names)} 3D datasets ({', '.join(names)}); "
                        "name one with the key Dataset", field, source)
                dataset = names[0]
            if dataset not in h5:
                raise _fail(f"{path.name} has no dataset {dataset!r}", field, source)
            ds = h5[dataset]
            data = ds[()]
            affine = np.asarray(ds.attrs["affine"], float) if "affine" in ds.attrs else None
    except SceneError:
        raise
    except Exception as exc:
        raise _fail(f"cannot read {path.name} with h5py: {exc}", field, source) from None
    if affine is not None and affine.shape != (4, 4):
        raise _fail(f"{path.name}:{dataset}: attribute affine must be 4 x 4, got "
                    f"{affine.shape}", field, source)
    return RawVolume(data, affine, None, "h5py", str(path))


# -- DICOM ------------------------------------------------------------------------------

def _dicom_slice(pydicom, path: Path, field, source):
    try:
        ds = pydicom.dcmread(str(path))
    except Exception as exc:
        raise _fail(f"cannot read {path} with pydicom: {exc}", field, source) from None
    if "PixelData" not in ds:
        raise _fail(f"{path} (pydicom): the file has no pixel data", field, source)
    rows, cols = int(ds.Rows), int(ds.Columns)
    spp = int(getattr(ds, "SamplesPerPixel", 1))
    alloc = int(getattr(ds, "BitsAllocated", 16))
    stored = int(getattr(ds, "BitsStored", alloc))
    nbytes = len(ds.PixelData)
    meta = getattr(ds, "file_meta", None)
    syntax = getattr(meta, "TransferSyntaxUID", None) if meta is not None else None
    compressed = bool(syntax is not None and syntax.is_compressed)
    if alloc == 8 and not compressed and nbytes >= 2 * rows * cols * spp:
        raise _fail(
            f"{path} (pydicom): BitsAllocated is 8 but the pixel data holds {nbytes} bytes "
            f"= 16 bits per pixel for {rows} x {cols}: the image is really 16-bit; set "
            "BitsAllocated/BitsStored to 16", field, source)
    if stored > alloc:
        raise _fail(f"{path} (pydicom): BitsStored {stored} exceeds BitsAllocated {alloc}",
                    field, source)
    try:
        pixels = ds.pixel_array
    except Exception as exc:
        raise _fail(f"cannot decode the pixels of {path} with pydicom: {exc}", field,
                    source) from None
    if pixels.ndim != 2:
        raise _fail(f"{path} (pydicom): expected one 2D greyscale slice, got pixels of "
                    f"shape {pixels.shape}", field, source)
    return ds, pixels


def _spacing(ds, path: Path, field, source) -> tuple[float, float, float]:
    r"""SCUS's reading: PixelSpacing ``a\b`` and SliceThickness -> (x: b, y: thickness, z: a)."""
    try:
        a, b = (float(v) for v in ds.PixelSpacing)
        t = float(ds.SliceThickness)
    except (AttributeError, TypeError, ValueError):
        raise _fail(f"{path} (pydicom): PixelSpacing and SliceThickness are needed to place "
                    "the slices", field, source) from None
    if min(a, b, t) <= 0:
        raise _fail(f"{path} (pydicom): PixelSpacing {a}\\{b} and SliceThickness {t} must be "
                    "> 0 mm", field, source)
    return b, t, a


def read_dicom_series(files, field=None, source=None, window_8bit: bool = False):
    """Stack one DICOM slice per file along y (list order), SCUS's layout.

    Parameters
    ----------
    files : sequence of str or Path
        One file per slice, in the order they are stacked along world y.
    field, source : str, optional
        Scene field and scene file, for messages.
    window_8bit : bool
        Convert each slice to 8 bits by its own min-max window (slice minimum -> 0,
        maximum -> 255, rounded to the nearest integer; a constant slice -> 0):
        SCUS's ``Dicom`` weighting. Otherwise the stored values are kept (labels).

    Returns
    -------
    data : (Rows, n_slices, Columns) ndarray
        uint8 when ``window_8bit``, else the slices' stored dtype; ``[x, y, z]``.
    spacing_mm : (3,) ndarray
        (PixelSpacing b, SliceThickness, PixelSpacing a) of the first file, mm.
    """
    files = [Path(f) for f in files]
    if not files:
        raise _fail("no DICOM files given", field, source)
    pydicom = _need("pydicom", "python3-pydicom", files[0], field, source)
    for f in files:
        if not f.is_file():
            raise _fail(f"DICOM file not found: {f}", field, source)
    ds0, first = _dicom_slice(pydicom, files[0], field, source)
    rows, cols = first.shape
    spacing = np.array(_spacing(ds0, files[0], field, source))
    dtype = np.uint8 if window_8bit else first.dtype
    data = np.empty((rows, len(files), cols), dtype=dtype)
    for s, f in enumerate(files):
        pixels = first if s == 0 else _dicom_slice(pydicom, f, field, source)[1]
        if pixels.shape != (rows, cols):
            raise _fail(f"{f} (pydicom): slice of {pixels.shape[0]} x {pixels.shape[1]} pixels, "
                        f"the first slice has {rows} x {cols}", field, source)
        data[:, s, :] = window(pixels) if window_8bit else pixels
    return data, spacing


def window(pixels) -> np.ndarray:
    """(R, C) uint8: min-max window of one slice (min -> 0, max -> 255, rounded)."""
    p = np.asarray(pixels, np.float64)
    lo, hi = float(p.min()), float(p.max())
    if hi <= lo:
        return np.zeros(p.shape, np.uint8)
    return np.rint((p - lo) * (255.0 / (hi - lo))).astype(np.uint8)


def _read_dicom_folder(path: Path, field, source) -> RawVolume:
    pydicom = _need("pydicom", "python3-pydicom", path, field, source)
    if path.is_file():
        files = [path]
    else:
        files = sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
    if not files:
        raise _fail(f"{path}: the DICOM folder is empty", field, source)
    keys = []
    for f in files:
        try:
            ds = pydicom.dcmread(str(f), stop_before_pixels=True)
        except Exception as exc:
            raise _fail(f"cannot read {f} with pydicom: {exc}", field, source) from None
        keys.append(int(getattr(ds, "InstanceNumber", 0) or 0))
    order = sorted(range(len(files)), key=lambda i: (keys[i], files[i].name))
    data, spacing = read_dicom_series([files[i] for i in order], field, source)
    return RawVolume(data, None, spacing, "pydicom", str(path))
