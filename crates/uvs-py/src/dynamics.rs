//! `uvs._core` bindings of `uvs_core::dynamics`: the class `RobotModel` (a Model plus its Data
//! workspace) and the inertial-parameter helpers. Conversion and validation only.

use numpy::{PyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use uvs_core::dynamics::{self, Data, Inertial, Model, UrdfOptions};

use crate::convert::{core_err, dvector, finite_result, matrix, scalar, to_py_dmatrix, vector};

/// The rigid-body dynamics of a URDF serial chain (see `uvs.Robot`).
#[pyclass(module = "uvs._core")]
pub struct RobotModel {
    model: Model,
    data: Data,
    /// Scratch copies of the joint-space arguments and the result (allocated once per model, so
    /// a call converts without allocating beyond its returned array).
    args: [Vec<f64>; 5],
    res: Vec<f64>,
}

fn model_err(e: uvs_core::UvsError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

impl RobotModel {
    /// The wrapped model (for the identification bindings).
    pub(crate) fn model(&self) -> &Model {
        &self.model
    }
}

impl RobotModel {
    fn build(
        xml: &str,
        tip_link: &str,
        base_link: Option<&str>,
        active_joints: Option<Vec<String>>,
        locked: Option<Vec<(String, f64)>>,
        check_inertia: bool,
    ) -> PyResult<RobotModel> {
        let base = match base_link {
            Some(b) => b.to_string(),
            None => Model::urdf_root_link(xml).map_err(model_err)?,
        };
        let active: Option<Vec<&str>> = active_joints
            .as_ref()
            .map(|v| v.iter().map(String::as_str).collect());
        let locked = locked.unwrap_or_default();
        let locked_ref: Vec<(&str, f64)> = locked.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        let opts = UrdfOptions { check_inertia };
        let model =
            Model::from_urdf_str_with(xml, &base, tip_link, active.as_deref(), &locked_ref, &opts)
                .map_err(model_err)?;
        Ok(RobotModel::new(model))
    }

    fn new(model: Model) -> RobotModel {
        let n = model.dof();
        let data = Data::new(&model);
        RobotModel {
            data,
            args: std::array::from_fn(|_| vec![0.0; n]),
            res: vec![0.0; 10 * n * n.max(1)],
            model,
        }
    }

    fn link(&self, name: &str) -> PyResult<usize> {
        self.model.link_index(name).map_err(|_| {
            let known: Vec<&str> = self.model.links().iter().map(|l| l.name.as_str()).collect();
            PyValueError::new_err(format!(
                "link: unknown link '{name}'; the model has {known:?}"
            ))
        })
    }

    /// Reads the joint-space arguments `objs` (named `names`) into the scratch vectors.
    fn read_args(&mut self, names: &[&str], objs: &[&Bound<'_, PyAny>]) -> PyResult<()> {
        for ((name, obj), dst) in names.iter().zip(objs).zip(self.args.iter_mut()) {
            read_joint_vector(name, obj, dst)?;
        }
        Ok(())
    }

    fn joint_vec(&self, name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        let v = dvector(name, obj)?;
        let n = self.model.dof();
        if v.len() != n {
            return Err(PyValueError::new_err(format!(
                "{name}: expected length {n}, got {}",
                v.len()
            )));
        }
        Ok(v)
    }
}

/// Reads a finite vector of exactly `dst.len()` numbers into `dst`: a contiguous float64 NumPy
/// array is copied straight from its data (no intermediate array); anything else goes through
/// [`dvector`] and its checks and messages.
fn read_joint_vector(name: &str, obj: &Bound<'_, PyAny>, dst: &mut [f64]) -> PyResult<()> {
    let n = dst.len();
    let fast = obj
        .cast::<PyArray1<f64>>()
        .ok()
        .and_then(|a| a.to_vec().ok());
    let v = match fast {
        Some(v) => v,
        None => dvector(name, obj)?,
    };
    if v.len() != n {
        return Err(PyValueError::new_err(format!(
            "{name}: expected length {n}, got {}",
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: contains a non-finite value"
        )));
    }
    dst.copy_from_slice(&v);
    Ok(())
}

/// Writes `values` into `out`, a writeable C-contiguous float64 array of shape `want`.
fn write_out<D: numpy::ndarray::Dimension>(
    out: &Bound<'_, PyArray<f64, D>>,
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
fn vector_out<'py>(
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
fn matrix_out<'py>(
    py: Python<'py>,
    out: Option<&Bound<'py, PyAny>>,
    rows: usize,
    cols: usize,
    values: &[f64],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    match out {
        None => {
            let view = numpy::ndarray::ArrayView2::from_shape((rows, cols), values)
                .map_err(|e| PyValueError::new_err(format!("result shape: {e}")))?;
            Ok(PyArray2::from_array(py, &view))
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

#[pymethods]
impl RobotModel {
    /// Builds the model from URDF text. `base_link=None`: the URDF's root link.
    #[staticmethod]
    #[pyo3(signature = (xml, tip_link, base_link=None, active_joints=None, locked=None, check_inertia=true))]
    fn from_urdf_str(
        xml: &str,
        tip_link: &str,
        base_link: Option<&str>,
        active_joints: Option<Vec<String>>,
        locked: Option<Vec<(String, f64)>>,
        check_inertia: bool,
    ) -> PyResult<RobotModel> {
        RobotModel::build(
            xml,
            tip_link,
            base_link,
            active_joints,
            locked,
            check_inertia,
        )
    }

    /// Builds the model from a URDF file.
    #[staticmethod]
    #[pyo3(signature = (path, tip_link, base_link=None, active_joints=None, locked=None, check_inertia=true))]
    fn from_urdf_file(
        path: std::path::PathBuf,
        tip_link: &str,
        base_link: Option<&str>,
        active_joints: Option<Vec<String>>,
        locked: Option<Vec<(String, f64)>>,
        check_inertia: bool,
    ) -> PyResult<RobotModel> {
        let xml = std::fs::read_to_string(&path).map_err(|e| {
            PyValueError::new_err(format!("path: cannot read '{}': {e}", path.display()))
        })?;
        RobotModel::build(
            &xml,
            tip_link,
            base_link,
            active_joints,
            locked,
            check_inertia,
        )
    }

    #[getter]
    fn dof(&self) -> usize {
        self.model.dof()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joint_names().to_vec()
    }

    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.model.links().iter().map(|l| l.name.clone()).collect()
    }

    #[getter]
    fn base_link(&self) -> String {
        self.model.base_link().to_string()
    }

    #[getter]
    fn tip_link(&self) -> String {
        self.model.tip_link().to_string()
    }

    #[getter]
    fn locked_joints(&self) -> Vec<(String, f64)> {
        self.model.locked_joints().to_vec()
    }

    /// (lower, upper, effort, velocity) of each active joint; ±inf for continuous joints.
    #[getter]
    fn joint_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let l = self.model.joint_limits();
        let flat: Vec<f64> = l
            .iter()
            .flat_map(|j| [j.lower, j.upper, j.effort, j.velocity])
            .collect();
        to_py_dmatrix(py, l.len(), 4, &flat)
    }

    #[getter]
    fn gravity_vector<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.model.gravity_vector().as_slice())
    }

    /// A copy of this model with another gravity vector (base frame, m/s²).
    fn with_gravity(&self, g: &Bound<'_, PyAny>) -> PyResult<RobotModel> {
        let g = vector::<3>("g", g)?;
        let model = self
            .model
            .clone()
            .with_gravity([g[0], g[1], g[2]])
            .map_err(core_err)?;
        Ok(RobotModel::new(model))
    }

    /// A copy of this model with other inertial parameters (10 per body).
    fn with_parameters(&self, params: &Bound<'_, PyAny>) -> PyResult<RobotModel> {
        let p = dvector("params", params)?;
        let model = self.model.clone().with_parameters(&p).map_err(core_err)?;
        Ok(RobotModel::new(model))
    }

    fn parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.model.parameters())
    }

    /// 4×4 pose of `link` in the base frame.
    fn fk<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.joint_vec("q", q)?;
        let li = self.link(link)?;
        let t = dynamics::link_pose(&self.model, &mut self.data, &q, li).map_err(core_err)?;
        let mut h = [0.0; 16];
        for r in 0..3 {
            for c in 0..3 {
                h[4 * r + c] = t.r[(r, c)];
            }
            h[4 * r + 3] = t.p[r];
        }
        h[15] = 1.0;
        finite_result("fk", &h)?;
        Ok(to_py_dmatrix(py, 4, 4, &h))
    }

    /// 3×n Jacobian (base frame) of a point given in `link`'s frame.
    fn point_jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
        point: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.joint_vec("q", q)?;
        let li = self.link(link)?;
        let p = vector::<3>("point", point)?;
        let n = self.model.dof();
        let mut j = vec![0.0; 3 * n];
        dynamics::point_jacobian(
            &self.model,
            &mut self.data,
            &q,
            li,
            &[p[0], p[1], p[2]],
            &mut j,
        )
        .map_err(core_err)?;
        finite_result("point_jacobian", &j)?;
        Ok(to_py_dmatrix(py, 3, n, &j))
    }

    #[pyo3(signature = (q, out=None))]
    fn mass_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.read_args(&["q"], &[q])?;
        let n = self.model.dof();
        let m = &mut self.res[..n * n];
        dynamics::mass_matrix(&self.model, &mut self.data, &self.args[0], m).map_err(core_err)?;
        finite_result("mass_matrix", m)?;
        matrix_out(py, out, n, n, m)
    }

    #[pyo3(signature = (q, dq, out=None))]
    fn coriolis_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.read_args(&["q", "dq"], &[q, dq])?;
        let n = self.model.dof();
        let [a0, a1, ..] = &self.args;
        let c = &mut self.res[..n * n];
        dynamics::coriolis_matrix(&self.model, &mut self.data, a0, a1, c).map_err(core_err)?;
        finite_result("coriolis_matrix", c)?;
        matrix_out(py, out, n, n, c)
    }

    #[pyo3(signature = (q, out=None))]
    fn gravity<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.read_args(&["q"], &[q])?;
        let n = self.model.dof();
        let g = &mut self.res[..n];
        dynamics::gravity(&self.model, &mut self.data, &self.args[0], g).map_err(core_err)?;
        finite_result("gravity", g)?;
        vector_out(py, out, g)
    }

    #[pyo3(signature = (q, dq, ddq, out=None))]
    fn inverse_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        ddq: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.read_args(&["q", "dq", "ddq"], &[q, dq, ddq])?;
        let n = self.model.dof();
        let [a0, a1, a2, ..] = &self.args;
        let t = &mut self.res[..n];
        dynamics::rnea(&self.model, &mut self.data, a0, a1, a2, t).map_err(core_err)?;
        finite_result("inverse_dynamics", t)?;
        vector_out(py, out, t)
    }

    #[pyo3(signature = (q, dq, dq_r, ddq_r, params=None))]
    fn slotine_li<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        dq_r: &Bound<'py, PyAny>,
        ddq_r: &Bound<'py, PyAny>,
        params: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.joint_vec("q", q)?;
        let dq = self.joint_vec("dq", dq)?;
        let dq_r = self.joint_vec("dq_r", dq_r)?;
        let ddq_r = self.joint_vec("ddq_r", ddq_r)?;
        let p = params.map(|p| dvector("params", p)).transpose()?;
        let mut t = vec![0.0; self.model.dof()];
        dynamics::slotine_li(
            &self.model,
            &mut self.data,
            &q,
            &dq,
            &dq_r,
            &ddq_r,
            p.as_deref(),
            &mut t,
        )
        .map_err(core_err)?;
        finite_result("slotine_li", &t)?;
        Ok(PyArray1::from_slice(py, &t))
    }

    #[pyo3(signature = (q, dq, dq_r, ddq_r, out=None))]
    fn regressor<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        dq_r: &Bound<'py, PyAny>,
        ddq_r: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.read_args(&["q", "dq", "dq_r", "ddq_r"], &[q, dq, dq_r, ddq_r])?;
        let n = self.model.dof();
        let [a0, a1, a2, a3, ..] = &self.args;
        let y = &mut self.res[..n * 10 * n];
        dynamics::regressor(&self.model, &mut self.data, a0, a1, a2, a3, y).map_err(core_err)?;
        finite_result("regressor", y)?;
        matrix_out(py, out, n, 10 * n, y)
    }

    #[allow(clippy::too_many_arguments)]
    fn regressor_transpose_mul<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        dq_r: &Bound<'py, PyAny>,
        ddq_r: &Bound<'py, PyAny>,
        sigma: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.joint_vec("q", q)?;
        let dq = self.joint_vec("dq", dq)?;
        let dq_r = self.joint_vec("dq_r", dq_r)?;
        let ddq_r = self.joint_vec("ddq_r", ddq_r)?;
        let sigma = self.joint_vec("sigma", sigma)?;
        let mut out = vec![0.0; 10 * self.model.dof()];
        dynamics::regressor_transpose_mul(
            &self.model,
            &mut self.data,
            &q,
            &dq,
            &dq_r,
            &ddq_r,
            &sigma,
            &mut out,
        )
        .map_err(core_err)?;
        finite_result("regressor_transpose_mul", &out)?;
        Ok(PyArray1::from_slice(py, &out))
    }

    #[pyo3(signature = (q, dq, tau, out=None))]
    fn forward_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.read_args(&["q", "dq", "tau"], &[q, dq, tau])?;
        let n = self.model.dof();
        let [a0, a1, a2, ..] = &self.args;
        let a = &mut self.res[..n];
        dynamics::forward_dynamics(&self.model, &mut self.data, a0, a1, a2, a).map_err(core_err)?;
        finite_result("forward_dynamics", a)?;
        vector_out(py, out, a)
    }
}

/// The 10 inertial parameters `[m, m·c, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]` (about the body origin)
/// from mass, centre of mass and the 3×3 inertia about the centre of mass.
#[pyfunction]
fn dyn_params_from_inertial<'py>(
    py: Python<'py>,
    mass: &Bound<'py, PyAny>,
    com: &Bound<'py, PyAny>,
    inertia: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = scalar("mass", mass)?;
    if m <= 0.0 {
        return Err(PyValueError::new_err("mass: must be positive"));
    }
    let c = vector::<3>("com", com)?;
    let i = matrix::<3, 3>("inertia", inertia)?;
    if (i - i.transpose()).amax() > 1e-12 * (1.0 + i.amax()) {
        return Err(PyValueError::new_err("inertia: must be symmetric"));
    }
    let p = Inertial {
        mass: m,
        com: c,
        inertia_com: i,
    }
    .to_params();
    finite_result("params_from_inertial", &p)?;
    Ok(PyArray1::from_slice(py, &p))
}

/// (mass, centre of mass, 3×3 inertia about the centre of mass) from 10 inertial parameters.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn dyn_inertial_from_params<'py>(
    py: Python<'py>,
    params: &Bound<'py, PyAny>,
) -> PyResult<(f64, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>)> {
    let p = dvector("params", params)?;
    let ine = Inertial::from_params(&p).map_err(core_err)?;
    let ic: Vec<f64> = (0..9).map(|k| ine.inertia_com[(k / 3, k % 3)]).collect();
    finite_result("inertial_from_params", &ic)?;
    finite_result("inertial_from_params", ine.com.as_slice())?;
    Ok((
        ine.mass,
        PyArray1::from_slice(py, ine.com.as_slice()),
        to_py_dmatrix(py, 3, 3, &ic),
    ))
}

/// True iff the 10 parameters are physically consistent (pseudo-inertia positive definite).
#[pyfunction]
#[pyo3(signature = (params, tol=1e-12))]
fn dyn_is_physically_consistent(params: &Bound<'_, PyAny>, tol: f64) -> PyResult<bool> {
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "tol: must be a finite number >= 0, got {tol}"
        )));
    }
    let p = dvector("params", params)?;
    if p.len() != 10 {
        return Err(PyValueError::new_err(format!(
            "params: expected length 10, got {}",
            p.len()
        )));
    }
    Ok(dynamics::is_physically_consistent(&p, tol))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RobotModel>()?;
    m.add_function(wrap_pyfunction!(dyn_params_from_inertial, m)?)?;
    m.add_function(wrap_pyfunction!(dyn_inertial_from_params, m)?)?;
    m.add_function(wrap_pyfunction!(dyn_is_physically_consistent, m)?)?;
    Ok(())
}
