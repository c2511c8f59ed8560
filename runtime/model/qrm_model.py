"""QRMModel: what is fixed per model, in the shape of Pinocchio's Model (the per-run working
state, Pinocchio's Data, lives in the simulation).

The generated set it came from (``directory``), its layout (sizes and names, read from
layout.json and checked against the compiled code), its CasADi functions (what the closed
loop, the controller and the plants are built from), the parameter vector and the backend
of its numpy methods.  Every size in the controller, the plants, the closed loop, the
missions, the sweeps and the figures is read from here; nothing in runtime/ is written for
one arm:

  nq = 6 + n        generalized coordinates [x, y, z, phi_r, phi_p, phi_y, joints]
  ns = 3 + n        shape variables zeta = [Phi, Theta] (paper §II-C)
  nx = 2 nq + 3     closed-loop state: the plant's (q, q') and the observer's z
  ndist = 3 + 2 nq  disturbance row: tau_dL, noise on q, noise on q'

The numpy methods, one per generated function (its signatures: the one list of them), are
built on first use, so the closed loop's use of a model never compiles the C extension.
They are attributes of the model's class, so ``help(model)`` and ``inspect.signature``
show each with its arguments, shapes, units and what it returns: a model object is an
instance of a subclass of QRMModel made once per generated set (``model_class``), which
holds the set's methods as descriptors (each builds the methods into the instance on
first use, then the instance's own attribute is found first: no lookup cost per call).
"""

from __future__ import annotations

import ctypes
import hashlib
import threading
from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from qrm_toolchain.formats.model_file import mass_names
from qrm_toolchain.runtime.model import compiled
from qrm_toolchain.runtime.model.compiled import Kernels
from qrm_toolchain.runtime.model.methods import Signature, kernel_docs, method_doc, method_signature, numpy_methods
from qrm_toolchain.runtime.model.sets import BASE_COORDINATES, check_layout, model_source, read_layout


class QRMModel:
    """The generated model with a fixed parameter vector.  Methods: one per generated
    function (``methods``: mass_matrix, coriolis_matrix, gravity, bias,
    mass_matrix_and_bias -> (M, h), forward_dynamics, locked_map, B, ...), the generated
    function's parameter vector as the optional ``params=`` (default: the model's
    ``params``); each takes the states as 1-D arrays or as rows of 2-D batches and returns
    a fresh array (a tuple of them for several outputs).  ``help(model)`` lists them with
    their arguments' shapes and units; ``inspect.signature(model.forward_dynamics)`` is
    ``(q, qd, tau, params=None)``.

    The base attitude is ZYX Euler angles, a chart singular at pitch = pi/2 + k pi, where
    the mass matrix in these coordinates is singular: ``forward_dynamics`` and
    ``forward_dynamics_derivatives`` (the methods that need M^-1) raise ValueError naming q
    there (|cos(phi_p)| < PITCH_SINGULAR_COS = 1e-6; beyond it cond(M) ~ 1/cos^2 stays below
    ~1e12); every other method is well defined there and returns its value.
    The simulation's closed loop does not go through these methods (it is compiled C of
    its own), so missions are unaffected."""

    backend: str
    params: np.ndarray
    param_names: tuple[str, ...]
    nq: int
    coordinate_names: tuple[str, ...]
    joint_names: tuple[str, ...]

    def __new__(
        cls, directory: Path, kernels: Kernels, params: np.ndarray | None = None, layout: dict[str, Any] | None = None
    ) -> QRMModel:
        # QRMModel(...) is an instance of the set's own subclass, which carries its methods
        if cls is QRMModel:
            cls = model_class(Path(directory), kernels.signatures, kernels.param_names)
        return super().__new__(cls)

    def __init__(
        self, directory: Path, kernels: Kernels, params: np.ndarray | None = None, layout: dict[str, Any] | None = None
    ) -> None:
        """The model of the generated set at directory, its layout checked against kernels
        (one backend's compiled code); params: the resolved vector (None: the code's defaults)."""
        self.directory = Path(directory)
        self.layout = read_layout(self.directory) if layout is None else layout
        check_layout(self.directory, self.layout, kernels.signatures, kernels.param_names, kernels.has_function)
        self._kernels = kernels
        self.backend = kernels.backend
        self.signatures = kernels.signatures
        self.geometry = kernels.geometry
        if params is None:
            params = np.array(kernels.defaults, dtype=float)
            params.setflags(write=False)
        self.params = params
        self._read_sizes(self.layout)

    def _read_sizes(self, layout: dict[str, Any]) -> None:
        self.name = layout["name"]
        self.nq = int(layout["nq"])
        self.ns = int(layout["ns"])
        self.n_joints = self.nq - BASE_COORDINATES
        self.nx = 2 * self.nq + 3
        self.ndist = 3 + 2 * self.nq
        self.coordinate_names = tuple(layout["coordinate_names"])
        self.joint_names = tuple(layout["joint_names"])
        self.param_names = tuple(layout["param_names"])
        self.n_params = len(self.param_names)
        index = {n: i for i, n in enumerate(self.param_names)}
        self.mass_index = tuple(index[k] for k in mass_names(len(layout["geometry"]["links_on"])))
        self.g_index = index["g"]

    def __repr__(self) -> str:
        # a few words, not the parameter vector (model.params, model.param_names hold it)
        return (
            f"<QRMModel {self.name!r}: nq={self.nq} ({self.n_joints} joints), {self.n_params} parameters, "
            f"backend={self.backend!r}, set {str(self.directory)!r}>"
        )

    # ------------------------------------------------------------------ numpy methods
    @property
    def methods(self) -> tuple[str, ...]:
        """The names of the numpy methods: the generated functions, in the set's order."""
        return tuple(sig[0] for sig in self.signatures)

    def _build_methods(self) -> None:
        self.__dict__.update(numpy_methods(self._kernels, self.params, self.coordinate_names, self.directory))

    def __getstate__(self) -> dict[str, Any]:
        # Pickled as what is fixed (the set, layout, parameters, backend); the compiled code,
        # its methods and the CasADi functions are rebuilt where it is unpickled.
        rebuilt = {*self.methods, "_kernels", "functions"}
        return {k: v for k, v in self.__dict__.items() if k not in rebuilt}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernels = compiled.kernels(self.directory, self.backend, check_functions=False)

    def __reduce__(self) -> tuple[Callable[[dict[str, Any]], QRMModel], tuple[dict[str, Any]]]:
        # the set's subclass is made at run time: unpickled through the function that makes it
        return _unpickle, (self.__getstate__(),)

    # ------------------------------------------------------------------ the closed loop's view
    @cached_property
    def functions(self) -> dict[str, Any]:
        """name -> casadi.Function of the generated CasADi module."""
        found: dict[str, Any] = compiled.casadi_module(self.directory).functions()
        return found

    @cached_property
    def default_params(self) -> np.ndarray:
        """The model file's parameter values, as the generated code records them."""
        return np.asarray(compiled.casadi_module(self.directory).DEFAULT_PARAMS, dtype=float)

    @cached_property
    def digest(self) -> str:
        """sha256 of the generated CasADi module: names the closed loops built from it."""
        return hashlib.sha256((self.directory / "casadi" / "qrm_casadi.py").read_bytes()).hexdigest()

    @property
    def model_file(self) -> Path:
        """The model file the set was generated from (a copy is kept with derived sets)."""
        return model_source(self.directory, self.layout)

    @property
    def shape_names(self) -> tuple[str, ...]:
        """zeta's coordinates: roll, pitch, yaw, then the joints (paper §II-C)."""
        return self.coordinate_names[3:]

    @property
    def reference_names(self) -> tuple[str, ...]:
        """The directly commanded shape coordinates: yaw and every joint (roll and
        pitch follow from the locked law, eqs. pitch/roll desired)."""
        return ("yaw", *self.joint_names)

    def mass(self, p: Any) -> Any:
        """Total mass m = m0 + m1 + ... + mK of a parameter vector p (numbers or SX)."""
        return sum(p[i] for i in self.mass_index)

    def gravity_acceleration(self, p: Any) -> Any:
        """g of a parameter vector p (numbers or SX); ``gravity`` is the generated G(q)."""
        return p[self.g_index]

    # ------------------------------------------------------------------ the C library
    @property
    def library_path(self) -> Path:
        """The compiled plain C library (any backend; compiles on first use)."""
        return compiled.library_path(self.directory)

    @property
    def lib(self) -> ctypes.CDLL:
        """ctypes handle on the C library: lib.qrm_mass_matrix(q_ptr, p_ptr, M_ptr), ..."""
        return compiled.c_library(self.directory)


class _NumpyMethod:
    """A numpy method on the set's class: on the class, a stub carrying the method's
    signature and docstring (what help() and inspect read); on an instance, the method
    itself, built on first use and stored in the instance (found first from then on)."""

    def __init__(self, sig: Signature, doc: str) -> None:
        self.name = sig[0]
        signature = method_signature(sig)

        def stub(model: Any = None, *args: Any, **kwargs: Any) -> Any:
            # QRMModel.mass_matrix(model, q) as Python's unbound methods are called
            if not isinstance(model, QRMModel):
                raise TypeError(f"{self.name} is a method of a model object (runtime.load_model())")
            return getattr(model, self.name)(*args, **kwargs)

        stub.__name__ = self.name
        stub.__qualname__ = f"QRMModel.{self.name}"
        stub.__doc__ = doc
        stub.__signature__ = signature  # type: ignore[attr-defined]
        self.stub = stub
        self.__doc__ = doc

    def __get__(self, obj: QRMModel | None, owner: type | None = None) -> Callable[..., Any]:
        if obj is None:
            return self.stub
        obj._build_methods()
        method: Callable[..., Any] = obj.__dict__[self.name]
        return method


_CLASSES: dict[tuple[str, str], type[QRMModel]] = {}
_CLASSES_LOCK = threading.Lock()  # one class per set, also when a sweep's threads load it


def model_class(
    directory: Path, signatures: tuple[Signature, ...], param_names: tuple[str, ...] = ()
) -> type[QRMModel]:
    """QRMModel's subclass for a generated set: its numpy methods as documented attributes
    (their docstrings from the set's header, runtime.model.methods.kernel_docs), made once
    per set and signatures."""
    key = (str(Path(directory).resolve()), repr((signatures, param_names)))
    with _CLASSES_LOCK:
        if key not in _CLASSES:
            _CLASSES[key] = _make_class(Path(directory), signatures, param_names)
        return _CLASSES[key]


def _make_class(directory: Path, signatures: tuple[Signature, ...], param_names: tuple[str, ...]) -> type[QRMModel]:
    docs = kernel_docs(directory)
    methods = {
        name: _NumpyMethod((name, ins, outs), method_doc((name, ins, outs), docs.get(name), param_names))
        for name, ins, outs in signatures
    }
    listing = "\n".join(f"  {name}: {docs[name].summary if name in docs else ''}" for name, _, _ in signatures)
    namespace: dict[str, Any] = {
        **methods,
        "__module__": QRMModel.__module__,
        "__qualname__": "QRMModel",
        "__doc__": f"{QRMModel.__doc__}\n\nThis generated set's methods:\n{listing}",
    }
    return type("QRMModel", (QRMModel,), namespace)


def _unpickle(state: dict[str, Any]) -> QRMModel:
    model = object.__new__(model_class(state["directory"], state["signatures"], state["param_names"]))
    model.__setstate__(state)
    return model
