//! `limbtrack._core.Model`: a model of the core, shared by the trackers made over it.

use crate::convert::{float_array, rows};
use crate::errors::{guarded, input_error};
use limbtrack_core::imu;
use limbtrack_core::kinematics::JointState;
use limbtrack_core::measurement::MeasurementModel;
use limbtrack_core::model::{Mounting, BUILTIN_MODELS};
use limbtrack_core::Model;
use numpy::{PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;

/// A kinematic chain with its sensors, gravity, field and default noise.
#[pyclass(name = "Model", module = "limbtrack._core", frozen)]
pub(crate) struct PyModel {
    pub(crate) inner: Arc<Model>,
}

impl PyModel {
    pub(crate) fn sensor(&self, name: &str) -> PyResult<usize> {
        self.inner.chain.sensor_index(name).ok_or_else(|| {
            input_error(format!(
                "model '{}' has no sensor '{name}' (sensors: {})",
                self.inner.name(),
                self.sensor_names().join(", ")
            ))
        })
    }

    fn sensor_names(&self) -> Vec<String> {
        self.inner.chain.sensors.iter().map(|s| s.name.clone()).collect()
    }
}

/// `{sensor: (position, rotation)}` of `mountings`, one per sensor of `model` in its order.
pub(crate) fn mountings_dict<'py>(
    py: Python<'py>,
    model: &Model,
    mountings: &[Mounting],
) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    for (sensor, m) in model.chain.sensors.iter().zip(mountings) {
        dict.set_item(&sensor.name, (m.position.to_vec(), m.rotation.to_vec()))?;
    }
    Ok(dict)
}

#[pymethods]
impl PyModel {
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Ok(PyModel { inner: Arc::new(guarded(|| Model::builtin(name))?) })
    }

    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        BUILTIN_MODELS.to_vec()
    }

    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Ok(PyModel { inner: Arc::new(guarded(|| Model::from_toml(text))?) })
    }

    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// `{sensor: (position, rotation)}`: where each sensor sits on its frame, in model order.
    #[getter]
    fn mountings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        mountings_dict(py, &self.inner, &self.inner.mountings())
    }

    /// The model with the named sensors mounted as `mountings` says, every other sensor and
    /// key as it was.
    fn with_mountings(&self, mountings: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut all = self.inner.mountings();
        for (name, value) in mountings.iter() {
            let name: String = name.extract()?;
            let s = self.sensor(&name)?;
            let (position, rotation): ([f64; 3], [f64; 4]) = value.extract().map_err(|_| {
                input_error(format!(
                    "mounting of sensor '{name}': expected (position [x, y, z] m, rotation [w, x, y, z])"
                ))
            })?;
            all[s] = Mounting { position, rotation };
        }
        Ok(PyModel { inner: Arc::new(guarded(|| self.inner.with_mountings(&all))?) })
    }

    /// Pickles as its TOML text, which is the whole model: batch workers and saved trackers
    /// get it back exactly.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        Ok((py.get_type::<PyModel>().getattr("from_toml")?, (self.inner.to_toml(),)))
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    #[getter]
    fn n_joints(&self) -> usize {
        self.inner.chain.n_joints()
    }

    /// Whether the model's base translates (`[base] free = true`).
    #[getter]
    fn free_base(&self) -> bool {
        self.inner.base.is_some()
    }

    /// Names of the joints whose rates turn no sensor (Chain::unobserved_joints).
    #[getter]
    fn unobserved_joints(&self) -> Vec<String> {
        self.inner.chain.unobserved_joints().into_iter().map(|j| self.inner.chain.joints[j].name.clone()).collect()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.chain.joints.iter().map(|j| j.name.clone()).collect()
    }

    #[getter]
    fn joint_labels(&self) -> Vec<String> {
        self.inner.chain.joints.iter().map(|j| j.label.clone()).collect()
    }

    #[getter]
    fn opensim_coordinates(&self) -> Vec<String> {
        self.inner.opensim_coordinates()
    }

    #[getter(sensor_names)]
    fn py_sensor_names(&self) -> Vec<String> {
        self.sensor_names()
    }

    fn channels(&self, sensor: &str) -> PyResult<Vec<&'static str>> {
        let s = self.sensor(sensor)?;
        Ok(self.inner.chain.sensors[s].channels.iter().map(|c| c.name()).collect())
    }

    fn measurement_columns(&self) -> Vec<String> {
        self.inner.measurement_columns()
    }

    fn state_columns(&self) -> Vec<String> {
        self.inner.state_columns()
    }

    fn depends_on(&self, sensor: &str) -> PyResult<Vec<usize>> {
        let s = self.sensor(sensor)?;
        Ok(self.inner.chain.depends_on(s).to_vec())
    }

    /// Noise-free readings for joint states given as (N, n_joints) arrays of q, dq, ddq.
    fn measure<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        ddq: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let chain = &self.inner.chain;
        let n = chain.n_joints();
        let shape = "a 2-D array (N, n_joints)";
        let q: PyReadonlyArray2<f64> = float_array(q, "q", shape)?.extract()?;
        let dq: PyReadonlyArray2<f64> = float_array(dq, "dq", shape)?.extract()?;
        let ddq: PyReadonlyArray2<f64> = float_array(ddq, "ddq", shape)?.extract()?;
        let (q, dq, ddq) = (q.as_array(), dq.as_array(), ddq.as_array());
        for (name, a) in [("q", &q), ("dq", &dq), ("ddq", &ddq)] {
            if a.ncols() != n || a.nrows() != q.nrows() {
                return Err(input_error(format!("{name}: expected shape ({}, {n}), got {:?}", q.nrows(), a.shape())));
            }
        }
        let m = chain.measurement_dim();
        let mut out = vec![0.0; q.nrows() * m];
        guarded(|| {
            for k in 0..q.nrows() {
                for s in 0..chain.n_sensors() {
                    let joints = chain.depends_on(s);
                    let offset = chain.measurement_offset(s);
                    imu::sensor_reading(
                        chain,
                        s,
                        |i| JointState { q: q[(k, joints[i])], dq: dq[(k, joints[i])], ddq: ddq[(k, joints[i])] },
                        &mut out[k * m + offset..k * m + offset + chain.sensor_dim(s)],
                    );
                }
            }
            Ok(())
        })?;
        rows(py, out, m)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(name={:?}, joints={:?}, sensors={:?})",
            self.inner.name(),
            self.joint_names(),
            self.sensor_names()
        )
    }
}
