//! Conversion and validation between Python objects and Rust values: the typed argument
//! converters of every binding, and the error mapping.
//!
//! An argument is declared with its type and the converter of its name,
//!
//! ```ignore
//! fn with_gravity(&self, #[pyo3(from_py_with = arg::g)] g: Vector<3>) -> PyResult<RobotModel>
//! ```
//!
//! and the function body gets a value of that type, checked (shape, finiteness, domain). Every
//! argument error is a `ValueError` whose message starts with the argument's name (`"g: expected
//! shape (3,), got (2,)"`).
//!
//! Why the `arg::NAME` converters and not plain `FromPyObject` arguments: PyO3 prefixes the name
//! of the argument (`"argument 'g': …"`) only to a `TypeError` raised during extraction and
//! passes every other exception unchanged (`pyo3::impl_::extract_argument::
//! argument_extraction_error`), and it does not tell a `FromPyObject` implementation which
//! argument it converts. So the types implement [`FromArg`] (a conversion that knows the name),
//! and `arg::g` is `FromArg::from_arg("g", …)`. The types also implement `FromPyObject` (a
//! `ValueError` without the name: `obj.extract::<Vector<3>>()`, containers of them).
//!
//! Errors of the core: [`core_err`] (bad input: `ValueError`) for stateless kernels and
//! construction; [`controller_err`] (`ControllerError`, a `RuntimeError`) for a controller or a
//! run that cannot continue from valid arguments; [`run_err`] for whole runs (a bad scenario or
//! duration is still a `ValueError`).

use nalgebra::{SMatrix, SVector, Vector2};
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyFloat, PyInt, PyList, PyString, PyTuple};
use uvs_core::wang_liu::{self as wl, PointJacobian};
use uvs_core::UvsError;

use crate::sim::ControllerError;

// ---------------------------------------------------------------------------------------------
// Errors

/// Maps a core error to a Python `ValueError` (bad input; the message names the argument).
pub fn core_err(err: UvsError) -> PyErr {
    PyValueError::new_err(err.to_string())
}

/// Maps a core error of a controller step, after its arguments were converted and validated
/// here, to `ControllerError`: the law cannot continue (a singular configuration, a point
/// estimated behind the camera, a diverging estimate).
pub fn controller_err(err: UvsError) -> PyErr {
    ControllerError::new_err(err.to_string())
}

/// Maps a core error of a whole run: a model or scenario that cannot be built, a wrong size or
/// a bad duration are bad input (`ValueError`); anything else stopped the run
/// (`ControllerError`).
pub fn run_err(err: UvsError) -> PyErr {
    match err {
        UvsError::Model(_)
        | UvsError::Shape { .. }
        | UvsError::Domain {
            arg: "duration", ..
        } => core_err(err),
        e => controller_err(e),
    }
}

/// A result computed from finite inputs that is not finite (an overflow for extreme inputs)
/// becomes a `ValueError` naming the function, instead of NaN or inf handed back silently.
pub fn finite_result(what: &str, values: &[f64]) -> PyResult<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{what}: the result is not finite (the inputs are too large for float64)"
        )))
    }
}

/// Why a conversion failed: a message about the value (the argument's name is prefixed by
/// [`FromArg`]), or a Python error passed on unchanged (a core error that names its own field).
pub enum ArgError {
    Msg(String),
    Py(PyErr),
}

impl From<PyErr> for ArgError {
    fn from(e: PyErr) -> Self {
        ArgError::Py(e)
    }
}

fn msg<T>(m: impl Into<String>) -> Result<T, ArgError> {
    Err(ArgError::Msg(m.into()))
}

/// The `ValueError` of argument `name`.
pub fn arg_error(name: &str, message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{name}: {message}"))
}

// ---------------------------------------------------------------------------------------------
// The conversion traits

/// A value converted from one Python object; errors do not know the argument's name.
pub trait Convert<'py>: Sized {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError>;
}

/// A value converted from the Python argument `name`: every error is a `ValueError` whose
/// message starts with `"name: "`.
pub trait FromArg<'py>: Sized {
    fn from_arg(name: &str, obj: &Bound<'py, PyAny>) -> PyResult<Self>;
}

fn named(name: &str, e: ArgError) -> PyErr {
    match e {
        ArgError::Msg(m) => arg_error(name, m),
        ArgError::Py(e) => e,
    }
}

impl<'py, T: Convert<'py>> FromArg<'py> for T {
    fn from_arg(name: &str, obj: &Bound<'py, PyAny>) -> PyResult<Self> {
        T::convert(obj).map_err(|e| named(name, e))
    }
}

/// An optional argument: `None` is `None`.
impl<'py, T: Convert<'py>> Convert<'py> for Option<T> {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        if obj.is_none() {
            Ok(None)
        } else {
            T::convert(obj).map(Some)
        }
    }
}

/// `FromPyObject` of the conversion types (a `ValueError` without the argument's name).
macro_rules! from_py_object {
    ($($ty:ty $(, const $c:ident)*);* $(;)?) => {$(
        impl<'a, 'py, $(const $c: usize),*> FromPyObject<'a, 'py> for $ty {
            type Error = PyErr;
            fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
                <$ty as Convert<'py>>::convert(&obj.to_owned()).map_err(|e| match e {
                    ArgError::Msg(m) => PyValueError::new_err(m),
                    ArgError::Py(e) => e,
                })
            }
        }
    )*};
}

/// The `#[pyo3(from_py_with = arg::NAME)]` converters, one per argument name:
/// `arg::q(obj) == FromArg::from_arg("q", obj)`.
pub mod arg {
    use super::FromArg;
    use pyo3::prelude::*;

    macro_rules! names {
        ($($name:ident)*) => {$(
            #[inline]
            pub fn $name<'py, T: FromArg<'py>>(obj: &Bound<'py, PyAny>) -> PyResult<T> {
                T::from_arg(stringify!($name), obj)
            }
        )*};
    }

    names! {
        a a_perp a_z b b1 b2 beta com corners_px ddq ddq_r desired dq dq_r dt duration epsilon eta
        f_alpha f_phi frame g gamma gamma_u inertia jacobians k1 k2 k3 kappa l lambda_ m m34 mass
        o_c p_v params phi point q q0 q7 qdot rho s_y scenario side sigma t tau theta theta0
        theta_hat u w weighting x y y_d y_dot yd_dot
    }
}

// ---------------------------------------------------------------------------------------------
// Arrays of real numbers

/// Reads `obj` as a float64 array: NumPy arrays of any real dtype, lists, tuples and scalars.
/// Strings, booleans, complex and object arrays are refused.
fn f64_array<'py>(obj: &Bound<'py, PyAny>) -> Result<PyReadonlyArrayDyn<'py, f64>, ArgError> {
    if let Ok(arr) = obj.extract::<PyReadonlyArrayDyn<'py, f64>>() {
        return Ok(arr);
    }
    const BAD: &str = "expected an array of real numbers";
    if obj.is_instance_of::<PyString>()
        || obj.is_instance_of::<PyBytes>()
        || obj.is_instance_of::<PyBool>()
    {
        return msg(BAD);
    }
    let np = obj.py().import("numpy")?;
    let Ok(arr) = np.call_method1("asarray", (obj,)) else {
        return msg(BAD);
    };
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "f") {
        return msg(BAD);
    }
    let arr = arr.call_method1("astype", ("float64",))?;
    match arr.cast_into::<PyArrayDyn<f64>>() {
        Ok(a) => Ok(a.readonly()),
        Err(_) => msg(BAD),
    }
}

fn all_finite(values: impl IntoIterator<Item = f64>) -> Result<(), ArgError> {
    if values.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        msg("contains a non-finite value")
    }
}

/// A Python float (or a subclass: `numpy.float64`) or int (not a bool): the fast path of the
/// scalars and of lists of numbers.
fn py_number(obj: &Bound<'_, PyAny>) -> Option<f64> {
    if obj.is_instance_of::<PyFloat>() || obj.is_exact_instance_of::<PyInt>() {
        obj.extract::<f64>().ok()
    } else {
        None
    }
}

/// Copies a list or tuple of exactly `out.len()` Python numbers into `out`; false (and `out`
/// partly written) for anything else.
fn copy_py_sequence(obj: &Bound<'_, PyAny>, out: &mut [f64]) -> bool {
    if !(obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>()) {
        return false;
    }
    if !obj.len().is_ok_and(|l| l == out.len()) {
        return false;
    }
    let Ok(it) = obj.try_iter() else {
        return false;
    };
    it.zip(out.iter_mut())
        .all(|(x, o)| x.ok().and_then(|x| py_number(&x)).map(|v| *o = v).is_some())
}

/// A finite real number (a Python or NumPy scalar, or an array of one element).
#[derive(Clone, Copy, Debug)]
pub struct Real(pub f64);

impl<'py> Convert<'py> for Real {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        let v = match py_number(obj) {
            Some(v) => v,
            None => {
                let arr = f64_array(obj)?;
                let view = arr.as_array();
                if view.len() != 1 || view.ndim() > 1 {
                    return msg(format!(
                        "expected a real number, got shape {:?}",
                        view.shape()
                    ));
                }
                view.iter().copied().next().unwrap_or(f64::NAN)
            }
        };
        all_finite([v])?;
        Ok(Real(v))
    }
}

/// A finite number > 0.
#[derive(Clone, Copy, Debug)]
pub struct Positive(pub f64);

impl Positive {
    fn check(v: f64) -> Result<Self, ArgError> {
        if v.is_finite() && v > 0.0 {
            Ok(Positive(v))
        } else {
            msg(format!("must be positive and finite, got {v}"))
        }
    }

    /// Checks argument `name` (a defaulted `f64` parameter, converted by PyO3).
    pub fn new(name: &str, v: f64) -> PyResult<Self> {
        Self::check(v).map_err(|e| named(name, e))
    }
}

impl<'py> Convert<'py> for Positive {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        Self::check(Real::convert(obj)?.0)
    }
}

/// A finite number ≥ 0.
#[derive(Clone, Copy, Debug)]
pub struct NonNegative(pub f64);

impl NonNegative {
    fn check(v: f64) -> Result<Self, ArgError> {
        if v.is_finite() && v >= 0.0 {
            Ok(NonNegative(v))
        } else {
            msg(format!("must be a finite number >= 0, got {v}"))
        }
    }

    /// Checks argument `name` (a defaulted `f64` parameter, converted by PyO3).
    pub fn new(name: &str, v: f64) -> PyResult<Self> {
        Self::check(v).map_err(|e| named(name, e))
    }
}

impl<'py> Convert<'py> for NonNegative {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        Self::check(Real::convert(obj)?.0)
    }
}

/// A finite vector of exactly `N` numbers (shape `(N,)`).
#[derive(Clone, Copy, Debug)]
pub struct Vector<const N: usize>(pub SVector<f64, N>);

impl<'py, const N: usize> Convert<'py> for Vector<N> {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        // Fast path for a list or tuple of exactly N Python numbers (no NumPy round trip);
        // anything else takes the general path and its error messages.
        let mut v = [0.0; N];
        if !copy_py_sequence(obj, &mut v) {
            let arr = f64_array(obj)?;
            let view = arr.as_array();
            if view.ndim() != 1 || view.len() != N {
                return msg(format!("expected shape ({N},), got {:?}", view.shape()));
            }
            for (o, x) in v.iter_mut().zip(view.iter()) {
                *o = *x;
            }
        }
        all_finite(v)?;
        Ok(Vector(SVector::from(v)))
    }
}

/// A finite scalar, or a `T`: the diagonal of a gain matrix given as one number for all its
/// entries or entry by entry.
#[derive(Clone, Debug)]
pub enum ScalarOr<T> {
    Scalar(f64),
    Values(T),
}

impl<'py, T: Convert<'py>> Convert<'py> for ScalarOr<T> {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        if let Some(v) = py_number(obj) {
            all_finite([v])?;
            return Ok(ScalarOr::Scalar(v));
        }
        let arr = f64_array(obj)?;
        let view = arr.as_array();
        if view.len() == 1 && view.ndim() <= 1 {
            let v = view.iter().copied().next().unwrap_or(f64::NAN);
            all_finite([v])?;
            return Ok(ScalarOr::Scalar(v));
        }
        T::convert(obj).map(ScalarOr::Values)
    }
}

impl<const N: usize> ScalarOr<Vector<N>> {
    /// The diagonal as a vector.
    pub fn diagonal(&self) -> SVector<f64, N> {
        match self {
            ScalarOr::Scalar(s) => SVector::repeat(*s),
            ScalarOr::Values(Vector(v)) => *v,
        }
    }
}

/// A finite matrix of exactly `R x C` numbers.
#[derive(Clone, Copy, Debug)]
pub struct Matrix<const R: usize, const C: usize>(pub SMatrix<f64, R, C>);

impl<'py, const R: usize, const C: usize> Convert<'py> for Matrix<R, C> {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        let arr = f64_array(obj)?;
        let view = arr.as_array();
        if view.shape() != [R, C] {
            return msg(format!("expected shape ({R}, {C}), got {:?}", view.shape()));
        }
        all_finite(view.iter().copied())?;
        Ok(Matrix(SMatrix::from_fn(|i, j| view[[i, j]])))
    }
}

/// Entries kept inline by [`FloatVec`] (no allocation up to this length).
const INLINE: usize = 16;

/// A finite 1-D vector of any length (joint-space values, parameters, samples), stored inline
/// up to 16 entries: contiguous float64 arrays and lists of numbers convert without allocating.
#[derive(Clone, Debug)]
pub struct FloatVec {
    inline: [f64; INLINE],
    heap: Vec<f64>,
    len: usize,
}

impl FloatVec {
    fn from_slice(values: &[f64]) -> Self {
        let mut out = FloatVec {
            inline: [0.0; INLINE],
            heap: Vec::new(),
            len: values.len(),
        };
        if values.len() <= INLINE {
            out.inline[..values.len()].copy_from_slice(values);
        } else {
            out.heap = values.to_vec();
        }
        out
    }

    pub fn as_slice(&self) -> &[f64] {
        if self.len <= INLINE {
            &self.inline[..self.len]
        } else {
            &self.heap
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    /// The values, checked to be exactly `n` (argument `name`).
    pub fn with_len(&self, name: &str, n: usize) -> PyResult<&[f64]> {
        if self.len == n {
            Ok(self.as_slice())
        } else {
            Err(arg_error(
                name,
                format!("expected length {n}, got {}", self.len),
            ))
        }
    }
}

impl<'py> Convert<'py> for FloatVec {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        // contiguous float64 arrays: copied straight from their data
        if let Ok(arr) = obj.cast::<PyArray1<f64>>() {
            // SAFETY: the data is copied at once, with the GIL held and no Rust borrow of any
            // array alive in this call (what `PyArray::to_vec` does, without its allocation);
            // the borrow tracking of `PyReadonlyArray` costs more than the copy.
            if let Ok(s) = unsafe { arr.as_slice() } {
                all_finite(s.iter().copied())?;
                return Ok(FloatVec::from_slice(s));
            }
        }
        // short lists and tuples of Python numbers
        if let Ok(l) = obj.len() {
            if l <= INLINE {
                let mut buf = [0.0; INLINE];
                if copy_py_sequence(obj, &mut buf[..l]) {
                    all_finite(buf[..l].iter().copied())?;
                    return Ok(FloatVec::from_slice(&buf[..l]));
                }
            }
        }
        let arr = f64_array(obj)?;
        let view = arr.as_array();
        if view.ndim() != 1 {
            return msg(format!(
                "expected a 1-D array, got shape {:?}",
                view.shape()
            ));
        }
        all_finite(view.iter().copied())?;
        let v: Vec<f64> = view.iter().copied().collect();
        Ok(FloatVec::from_slice(&v))
    }
}

/// A finite (rows, cols) array, row-major; a 1-D array is one column.
#[derive(Clone, Debug)]
pub struct Table {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Table {
    /// The table, checked to have `n` columns (argument `name`).
    pub fn with_cols(self, name: &str, n: usize) -> PyResult<Self> {
        if self.cols == n {
            Ok(self)
        } else {
            Err(arg_error(
                name,
                format!(
                    "expected shape (rows, {n}), got ({}, {})",
                    self.rows, self.cols
                ),
            ))
        }
    }
}

impl<'py> Convert<'py> for Table {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        let arr = f64_array(obj)?;
        let view = arr.as_array();
        let (rows, cols) = match *view.shape() {
            [r, c] => (r, c),
            [r] => (r, 1),
            ref s => return msg(format!("expected shape (rows, columns), got {s:?}")),
        };
        all_finite(view.iter().copied())?;
        Ok(Table {
            rows,
            cols,
            data: view.iter().copied().collect(),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Image points and point Jacobians (Wang & Liu)

/// A finite (k, C) array of k points, 1 ≤ k ≤ 8, in fixed storage.
#[derive(Clone, Copy, Debug)]
pub struct Points<const C: usize> {
    p: [SVector<f64, C>; wl::K_MAX],
    k: usize,
}

impl<const C: usize> Points<C> {
    pub fn as_slice(&self) -> &[SVector<f64, C>] {
        &self.p[..self.k]
    }

    pub fn len(&self) -> usize {
        self.k
    }

    /// The points, checked to be exactly `k` (argument `name`).
    pub fn with_len(&self, name: &str, k: usize) -> PyResult<&[SVector<f64, C>]> {
        if self.k == k {
            Ok(self.as_slice())
        } else {
            Err(arg_error(
                name,
                format!("expected {k} points, got {}", self.k),
            ))
        }
    }
}

impl<'py, const C: usize> Convert<'py> for Points<C> {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        let arr = f64_array(obj)?;
        let v = arr.as_array();
        let shape = v.shape();
        if shape.len() != 2 || shape[1] != C || shape[0] == 0 || shape[0] > wl::K_MAX {
            return msg(format!(
                "expected shape (k, {C}) with 1 <= k <= {}, got {shape:?}",
                wl::K_MAX
            ));
        }
        all_finite(v.iter().copied())?;
        let mut p = [SVector::<f64, C>::zeros(); wl::K_MAX];
        for (i, pi) in p.iter_mut().enumerate().take(shape[0]) {
            *pi = SVector::from_fn(|c, _| v[[i, c]]);
        }
        Ok(Points { p, k: shape[0] })
    }
}

/// A finite (k, 3, n) array of point Jacobians, 1 ≤ k ≤ 8, 1 ≤ n ≤ 7, in fixed storage
/// (columns n.. zero).
#[derive(Clone, Copy, Debug)]
pub struct Jacobians {
    j: [PointJacobian; wl::K_MAX],
    k: usize,
    n: usize,
}

impl Jacobians {
    /// The number of joints `n`.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// The Jacobians, checked to be exactly `k` (argument `name`).
    pub fn with_len(&self, name: &str, k: usize) -> PyResult<&[PointJacobian]> {
        if self.k == k {
            Ok(&self.j[..k])
        } else {
            Err(arg_error(
                name,
                format!(
                    "expected shape ({k}, 3, n) with 1 <= n <= {}, got ({}, 3, {})",
                    wl::N_MAX,
                    self.k,
                    self.n
                ),
            ))
        }
    }
}

impl<'py> Convert<'py> for Jacobians {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        let arr = f64_array(obj)?;
        let v = arr.as_array();
        let s = v.shape();
        if s.len() != 3
            || s[0] == 0
            || s[0] > wl::K_MAX
            || s[1] != 3
            || s[2] == 0
            || s[2] > wl::N_MAX
        {
            return msg(format!(
                "expected shape (k, 3, n) with 1 <= k <= {}, 1 <= n <= {}, got {s:?}",
                wl::K_MAX,
                wl::N_MAX
            ));
        }
        all_finite(v.iter().copied())?;
        let (k, n) = (s[0], s[2]);
        let mut j = [PointJacobian::zeros(); wl::K_MAX];
        for (i, ji) in j.iter_mut().enumerate().take(k) {
            *ji = PointJacobian::from_fn(|r, c| if c < n { v[[i, r, c]] } else { 0.0 });
        }
        Ok(Jacobians { j, k, n })
    }
}

// ---------------------------------------------------------------------------------------------
// Marker corners and camera frames

/// The four marker corners in pixels, a finite (4, 2) array.
#[derive(Clone, Copy, Debug)]
pub struct Corners(pub [Vector2<f64>; 4]);

impl<'py> Convert<'py> for Corners {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        const BAD: &str = "expected corners of shape (4, 2)";
        let mut c = [Vector2::zeros(); 4];
        if let Ok(arr) = obj.extract::<numpy::PyReadonlyArray2<'py, f64>>() {
            let v = arr.as_array();
            if v.shape() != [4, 2] {
                return msg(BAD);
            }
            for (i, ci) in c.iter_mut().enumerate() {
                *ci = Vector2::new(v[[i, 0]], v[[i, 1]]);
            }
        } else {
            let m = match Matrix::<4, 2>::convert(obj) {
                Ok(Matrix(m)) => m,
                Err(ArgError::Msg(m)) if m.starts_with("expected shape") => return msg(BAD),
                Err(e) => return Err(e),
            };
            for (i, ci) in c.iter_mut().enumerate() {
                *ci = Vector2::new(m[(i, 0)], m[(i, 1)]);
            }
        }
        if c.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
            return msg("corners contain a non-finite value");
        }
        Ok(Corners(c))
    }
}

/// A camera frame `(t_capture, corners (4, 2))` with a finite capture time and corners whose
/// diagonals cross (an `Option<Frame>` argument: `None` is no frame).
#[derive(Clone, Copy, Debug)]
pub struct Frame(pub f64, pub [Vector2<f64>; 4]);

impl Frame {
    /// The frame as the core takes it.
    pub fn get(&self) -> (f64, &[Vector2<f64>; 4]) {
        (self.0, &self.1)
    }
}

impl<'py> Convert<'py> for Frame {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        const BAD: &str = "expected None or (t_capture, corners of shape (4, 2))";
        let Ok(tup) = obj.cast::<PyTuple>() else {
            return msg(BAD);
        };
        if tup.len() != 2 {
            return msg(BAD);
        }
        let Ok(ts) = tup.get_item(0)?.extract::<f64>() else {
            return msg(BAD);
        };
        if !ts.is_finite() {
            return msg("t_capture is not finite");
        }
        let Corners(corners) = Corners::convert(&tup.get_item(1)?)?;
        if uvs_core::sim::camera::quad_centroid(&corners).is_none() {
            return msg("degenerate marker corners (no two diagonals cross)");
        }
        Ok(Frame(ts, corners))
    }
}

from_py_object! {
    Real; Positive; NonNegative; Vector<N>, const N;
    Matrix<R, C>, const R, const C; FloatVec; Table; Points<C>, const C; Jacobians; Corners;
    Frame;
}

// ---------------------------------------------------------------------------------------------
// Results

/// A NumPy (N,) array from a fixed-size vector.
pub fn to_py_vector<'py, const N: usize>(
    py: Python<'py>,
    v: &SVector<f64, N>,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// A NumPy (R, C) array from a fixed-size matrix.
pub fn to_py_matrix<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A NumPy (r, c) array from a row-major slice.
pub fn to_py_dmatrix<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: &[f64],
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows, cols), |(i, j)| data[i * cols + j]).into_pyarray(py)
}

/// A NumPy (rows, cols) array of the top-left block of a fixed-size matrix.
pub fn to_py_block<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
    rows: usize,
    cols: usize,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows, cols), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A NumPy (k, 2) array of image points.
pub fn to_py_points<'py>(py: Python<'py>, v: &[Vector2<f64>]) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((v.len(), 2), |(i, j)| v[i][j]).into_pyarray(py)
}

/// Writes `values` into `out`, a writeable C-contiguous float64 array of shape `want`.
fn write_out<D: numpy::ndarray::Dimension>(
    out: &Bound<'_, numpy::PyArray<f64, D>>,
    values: &[f64],
    want: &[usize],
) -> PyResult<()> {
    if out.shape() != want {
        return Err(PyValueError::new_err(format!(
            "out: expected shape {want:?}, got {:?}",
            out.shape()
        )));
    }
    let mut rw = out
        .try_readwrite()
        .map_err(|_| PyValueError::new_err("out: the array is not writeable (or in use)"))?;
    let dst = rw
        .as_slice_mut()
        .map_err(|_| PyValueError::new_err("out: the array must be C-contiguous"))?;
    dst.copy_from_slice(values);
    Ok(())
}

/// The result as a new (len,) array, or written into `out` (a C-contiguous float64 array of
/// that shape, returned).
pub fn vector_out<'py>(
    py: Python<'py>,
    out: Option<&Bound<'py, PyAny>>,
    values: &[f64],
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    match out {
        None => Ok(PyArray1::from_slice(py, values)),
        Some(o) => {
            let a = o.cast::<PyArray1<f64>>().map_err(|_| {
                PyValueError::new_err("out: expected a float64 array of 1 dimension")
            })?;
            write_out(a, values, &[values.len()])?;
            Ok(a.clone())
        }
    }
}

/// The result as a new (rows, cols) array, or written into `out` (returned).
pub fn matrix_out<'py>(
    py: Python<'py>,
    out: Option<&Bound<'py, PyAny>>,
    rows: usize,
    cols: usize,
    values: &[f64],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    match out {
        None => {
            if values.len() != rows * cols {
                return Err(PyValueError::new_err(format!(
                    "result shape: {} values for {rows} × {cols}",
                    values.len()
                )));
            }
            // SAFETY: a new C-contiguous array that nothing else references yet, filled at
            // once with the GIL held (what `PyArray2::from_array` does through an ndarray
            // view, which costs more than the copy for small results).
            let a = unsafe { PyArray2::<f64>::new(py, [rows, cols], false) };
            unsafe { a.as_slice_mut() }
                .map_err(|e| PyValueError::new_err(format!("result: {e}")))?
                .copy_from_slice(values);
            Ok(a)
        }
        Some(o) => {
            let a = o.cast::<PyArray2<f64>>().map_err(|_| {
                PyValueError::new_err("out: expected a float64 array of 2 dimensions")
            })?;
            write_out(a, values, &[rows, cols])?;
            Ok(a.clone())
        }
    }
}
