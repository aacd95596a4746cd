//! `uvs._core` bindings of `uvs_core::dynamics`: the class `RobotModel` (a Model plus its Data
//! workspace) and the inertial-parameter helpers. Conversion and validation only.

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use uvs_core::dynamics::{self, Data, Inertial, Model, UrdfOptions};

use crate::convert::{
    arg, core_err, finite_result, matrix_out, to_py_dmatrix, vector_out, FloatVec, Matrix,
    NonNegative, Positive, Vector,
};

/// The rigid-body dynamics of a URDF serial chain (see `uvs.Robot`).
#[pyclass(module = "uvs._core")]
pub struct RobotModel {
    model: Model,
    data: Data,
    /// Scratch for the result (allocated once per model, so a call allocates nothing beyond
    /// its returned array; the joint-space arguments are [`FloatVec`]s, inline).
    res: Vec<f64>,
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
            None => Model::urdf_root_link(xml).map_err(core_err)?,
        };
        let active: Option<Vec<&str>> = active_joints
            .as_ref()
            .map(|v| v.iter().map(String::as_str).collect());
        let locked = locked.unwrap_or_default();
        let locked_ref: Vec<(&str, f64)> = locked.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        let opts = UrdfOptions { check_inertia };
        let model =
            Model::from_urdf_str_with(xml, &base, tip_link, active.as_deref(), &locked_ref, &opts)
                .map_err(core_err)?;
        Ok(RobotModel::new(model))
    }

    fn new(model: Model) -> RobotModel {
        let n = model.dof();
        let data = Data::new(&model);
        RobotModel {
            data,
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
    fn with_gravity(&self, #[pyo3(from_py_with = arg::g)] g: Vector<3>) -> PyResult<RobotModel> {
        let model = self
            .model
            .clone()
            .with_gravity(g.0.into())
            .map_err(core_err)?;
        Ok(RobotModel::new(model))
    }

    /// A copy of this model with other inertial parameters (10 per body).
    fn with_parameters(
        &self,
        #[pyo3(from_py_with = arg::params)] params: FloatVec,
    ) -> PyResult<RobotModel> {
        let model = self
            .model
            .clone()
            .with_parameters(params.as_slice())
            .map_err(core_err)?;
        Ok(RobotModel::new(model))
    }

    fn parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.model.parameters())
    }

    /// 4×4 pose of `link` in the base frame.
    fn fk<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        link: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let li = self.link(link)?;
        let t =
            dynamics::link_pose(&self.model, &mut self.data, q.as_slice(), li).map_err(core_err)?;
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
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        link: &str,
        #[pyo3(from_py_with = arg::point)] point: Vector<3>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let li = self.link(link)?;
        let n = self.model.dof();
        let j = &mut self.res[..3 * n];
        dynamics::point_jacobian(
            &self.model,
            &mut self.data,
            q.as_slice(),
            li,
            &point.0.into(),
            j,
        )
        .map_err(core_err)?;
        finite_result("point_jacobian", j)?;
        Ok(to_py_dmatrix(py, 3, n, j))
    }

    #[pyo3(signature = (q, out=None))]
    fn mass_matrix<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.model.dof();
        let m = &mut self.res[..n * n];
        dynamics::mass_matrix(&self.model, &mut self.data, q.as_slice(), m).map_err(core_err)?;
        finite_result("mass_matrix", m)?;
        matrix_out(py, out, n, n, m)
    }

    #[pyo3(signature = (q, dq, out=None))]
    fn coriolis_matrix<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.model.dof();
        let c = &mut self.res[..n * n];
        dynamics::coriolis_matrix(&self.model, &mut self.data, q.as_slice(), dq.as_slice(), c)
            .map_err(core_err)?;
        finite_result("coriolis_matrix", c)?;
        matrix_out(py, out, n, n, c)
    }

    #[pyo3(signature = (q, out=None))]
    fn gravity<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let g = &mut self.res[..n];
        dynamics::gravity(&self.model, &mut self.data, q.as_slice(), g).map_err(core_err)?;
        finite_result("gravity", g)?;
        vector_out(py, out, g)
    }

    #[pyo3(signature = (q, dq, ddq, out=None))]
    fn inverse_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
        #[pyo3(from_py_with = arg::ddq)] ddq: FloatVec,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let t = &mut self.res[..n];
        dynamics::rnea(
            &self.model,
            &mut self.data,
            q.as_slice(),
            dq.as_slice(),
            ddq.as_slice(),
            t,
        )
        .map_err(core_err)?;
        finite_result("inverse_dynamics", t)?;
        vector_out(py, out, t)
    }

    #[pyo3(signature = (q, dq, dq_r, ddq_r, params=None))]
    fn slotine_li<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
        #[pyo3(from_py_with = arg::dq_r)] dq_r: FloatVec,
        #[pyo3(from_py_with = arg::ddq_r)] ddq_r: FloatVec,
        #[pyo3(from_py_with = arg::params)] params: Option<FloatVec>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let t = &mut self.res[..n];
        dynamics::slotine_li(
            &self.model,
            &mut self.data,
            q.as_slice(),
            dq.as_slice(),
            dq_r.as_slice(),
            ddq_r.as_slice(),
            params.as_ref().map(FloatVec::as_slice),
            t,
        )
        .map_err(core_err)?;
        finite_result("slotine_li", t)?;
        Ok(PyArray1::from_slice(py, t))
    }

    /// `Y(q, q̇, q̇_r, q̈_r)`; `regressor(q, dq, dq, ddq)` (the same object for `dq` and `dq_r`,
    /// the regressor of inverse dynamics) converts it once.
    #[pyo3(signature = (q, dq, dq_r, ddq_r, out=None))]
    fn regressor<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        dq: &Bound<'py, PyAny>,
        dq_r: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = arg::ddq_r)] ddq_r: FloatVec,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let dq_v: FloatVec = arg::dq(dq)?;
        let dq_r_v: Option<FloatVec> = if dq_r.is(dq) {
            None
        } else {
            Some(arg::dq_r(dq_r)?)
        };
        let dq_r_s = dq_r_v.as_ref().map_or(dq_v.as_slice(), FloatVec::as_slice);
        let n = self.model.dof();
        let y = &mut self.res[..n * 10 * n];
        dynamics::regressor(
            &self.model,
            &mut self.data,
            q.as_slice(),
            dq_v.as_slice(),
            dq_r_s,
            ddq_r.as_slice(),
            y,
        )
        .map_err(core_err)?;
        finite_result("regressor", y)?;
        matrix_out(py, out, n, 10 * n, y)
    }

    fn regressor_transpose_mul<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
        #[pyo3(from_py_with = arg::dq_r)] dq_r: FloatVec,
        #[pyo3(from_py_with = arg::ddq_r)] ddq_r: FloatVec,
        #[pyo3(from_py_with = arg::sigma)] sigma: FloatVec,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let out = &mut self.res[..10 * n];
        dynamics::regressor_transpose_mul(
            &self.model,
            &mut self.data,
            q.as_slice(),
            dq.as_slice(),
            dq_r.as_slice(),
            ddq_r.as_slice(),
            sigma.as_slice(),
            out,
        )
        .map_err(core_err)?;
        finite_result("regressor_transpose_mul", out)?;
        Ok(PyArray1::from_slice(py, out))
    }

    #[pyo3(signature = (q, dq, tau, out=None))]
    fn forward_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
        #[pyo3(from_py_with = arg::tau)] tau: FloatVec,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let a = &mut self.res[..n];
        dynamics::forward_dynamics(
            &self.model,
            &mut self.data,
            q.as_slice(),
            dq.as_slice(),
            tau.as_slice(),
            a,
        )
        .map_err(core_err)?;
        finite_result("forward_dynamics", a)?;
        vector_out(py, out, a)
    }
}

/// The 10 inertial parameters `[m, m·c, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]` (about the body origin)
/// from mass, centre of mass and the 3×3 inertia about the centre of mass.
#[pyfunction]
fn dyn_params_from_inertial<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::mass)] mass: Positive,
    #[pyo3(from_py_with = arg::com)] com: Vector<3>,
    #[pyo3(from_py_with = arg::inertia)] inertia: Matrix<3, 3>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let i = inertia.0;
    if (i - i.transpose()).amax() > 1e-12 * (1.0 + i.amax()) {
        return Err(PyValueError::new_err("inertia: must be symmetric"));
    }
    let p = Inertial {
        mass: mass.0,
        com: com.0,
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
    #[pyo3(from_py_with = arg::params)] params: FloatVec,
) -> PyResult<(f64, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>)> {
    let ine = Inertial::from_params(params.as_slice()).map_err(core_err)?;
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
fn dyn_is_physically_consistent(
    #[pyo3(from_py_with = arg::params)] params: FloatVec,
    tol: f64,
) -> PyResult<bool> {
    let tol = NonNegative::new("tol", tol)?;
    Ok(dynamics::is_physically_consistent(
        params.with_len("params", 10)?,
        tol.0,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RobotModel>()?;
    m.add_function(wrap_pyfunction!(dyn_params_from_inertial, m)?)?;
    m.add_function(wrap_pyfunction!(dyn_inertial_from_params, m)?)?;
    m.add_function(wrap_pyfunction!(dyn_is_physically_consistent, m)?)?;
    Ok(())
}
