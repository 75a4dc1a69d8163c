// Optional compiled plant step of stsmc_pin.simulate (see _build_rk4.py).
//
// One control period of the plant: `substeps` classic RK4 steps of
// dq/dt = v, dv/dt = aba(q, v, tau + tau_d) with the torque held, calling
// Pinocchio's own precompiled ABA (the function pinocchio.aba calls, world
// convention) on the caller's pin.Model, passed as its serialized string. The stage arithmetic
// and the divergence tests are those of the Python path in simulate.py,
// operation for operation. No control law runs here: the controller stays in
// Python, the one implementation.
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <cmath>
#include <string>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/serialization.hpp>

namespace {

struct Plant {
  pinocchio::Model model;
  pinocchio::Data data;
  Eigen::VectorXd xs, stages, incr, u;  // stage state, 4 stage derivatives [v, a], increment, input
};

const char *const kCapsule = "stsmc_pin._rk4.Plant";
// ABA in the world convention: the same accelerations as the default local
// one to round-off, and 5-10 % faster on 6-7 joint arms. The Python path
// of simulate.py passes the same convention.
const pinocchio::Convention kWorld = pinocchio::Convention::WORLD;

void destroy(PyObject *capsule) {
  delete static_cast<Plant *>(PyCapsule_GetPointer(capsule, kCapsule));
}

PyObject *create(PyObject *, PyObject *arg) {
  char *text = nullptr;
  Py_ssize_t len = 0;
  if (PyBytes_AsStringAndSize(arg, &text, &len) < 0) return nullptr;
  Plant *plant = new Plant();
  try {
    plant->model.loadFromString(std::string(text, static_cast<size_t>(len)));
  } catch (const std::exception &exc) {
    delete plant;
    PyErr_Format(PyExc_ValueError, "model: not a serialized pin.Model (%s)", exc.what());
    return nullptr;
  }
  plant->data = pinocchio::Data(plant->model);
  const Eigen::Index nv = plant->model.nv;
  plant->xs.setZero(2 * nv);
  plant->stages.setZero(8 * nv);
  plant->incr.setZero(2 * nv);
  plant->u.setZero(nv);
  return PyCapsule_New(plant, kCapsule, destroy);
}

// A C-contiguous float64 buffer of exactly n values (writable if asked).
bool get_vector(PyObject *obj, Py_buffer *view, Py_ssize_t n, bool writable, const char *name) {
  const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
  if (PyObject_GetBuffer(obj, view, flags) < 0) return false;
  if (view->itemsize != 8 || view->format == nullptr || view->format[0] != 'd' ||
      view->format[1] != '\0' || view->len != n * 8) {
    PyBuffer_Release(view);
    PyErr_Format(PyExc_ValueError, "%s: expected a contiguous float64 array of %zd values", name,
                 n);
    return false;
  }
  return true;
}

double dot(const double *a, Eigen::Index n) {
  double acc = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) acc += a[i] * a[i];
  return acc;
}

// step(plant, x, tau, d, h, substeps, v_max2) -> int
//   x: [q, v] (2 nv,), advanced in place over one control period;
//   tau: held torque (nv,); d: None or the disturbance at each stage time,
//   (substeps, 3, nv) at ts, ts + h/2, ts + h; h: RK4 step [s].
// Returns 0, 1 if tau is not finite (x untouched), or 2 if the cheap
// divergence test fires on the new x (v.v > v_max2 or x.x not finite).
PyObject *step(PyObject *, PyObject *const *args, Py_ssize_t nargs) {
  if (nargs != 7) {
    PyErr_SetString(PyExc_TypeError, "step(plant, x, tau, d, h, substeps, v_max2): 7 arguments");
    return nullptr;
  }
  Plant *plant = static_cast<Plant *>(PyCapsule_GetPointer(args[0], kCapsule));
  if (plant == nullptr) return nullptr;
  const double h = PyFloat_AsDouble(args[4]);
  const long substeps = PyLong_AsLong(args[5]);
  const double v_max2 = PyFloat_AsDouble(args[6]);
  if (PyErr_Occurred()) return nullptr;
  const Eigen::Index nv = plant->model.nv;
  const bool disturbed = args[3] != Py_None;
  Py_buffer xbuf, tbuf, dbuf;
  if (!get_vector(args[1], &xbuf, 2 * nv, true, "x")) return nullptr;
  if (!get_vector(args[2], &tbuf, nv, false, "tau")) {
    PyBuffer_Release(&xbuf);
    return nullptr;
  }
  if (disturbed && !get_vector(args[3], &dbuf, substeps * 3 * nv, false, "d")) {
    PyBuffer_Release(&xbuf);
    PyBuffer_Release(&tbuf);
    return nullptr;
  }
  const double *tau = static_cast<const double *>(tbuf.buf);
  long code = 0;
  if (!std::isfinite(dot(tau, nv))) code = 1;
  if (code == 0) {
    Eigen::Map<Eigen::VectorXd> x(static_cast<double *>(xbuf.buf), 2 * nv);
    Eigen::Map<const Eigen::VectorXd> tau_held(tau, nv);
    const double *d = disturbed ? static_cast<const double *>(dbuf.buf) : nullptr;
    const double half_h = 0.5 * h;
    const double sixth = h / 6.0;
    const double w[4] = {1.0 * sixth, 2.0 * sixth, 2.0 * sixth, 1.0 * sixth};
    Plant &p = *plant;
    double *k = p.stages.data();
    Eigen::Map<Eigen::VectorXd> k0(k, 2 * nv), k1(k + 2 * nv, 2 * nv), k2(k + 4 * nv, 2 * nv),
        k3(k + 6 * nv, 2 * nv);
    // u = tau, or tau + d at the stage's time, as np.add(tau, dist(t)) does.
    auto input = [&](long j, int stage) -> const Eigen::VectorXd & {
      if (d == nullptr) {
        p.u = tau_held;
      } else {
        p.u = tau_held + Eigen::Map<const Eigen::VectorXd>(d + (3 * j + stage) * nv, nv);
      }
      return p.u;
    };
    Py_BEGIN_ALLOW_THREADS;
    for (long j = 0; j < substeps; ++j) {
      k0.head(nv) = x.tail(nv);  // stage 1 at (ts, x)
      k0.tail(nv) = pinocchio::aba(p.model, p.data, x.head(nv), x.tail(nv), input(j, 0), kWorld);
      p.xs = k0 * half_h;  // stage 2 at ts + h/2
      p.xs += x;
      k1.head(nv) = p.xs.tail(nv);
      k1.tail(nv) = pinocchio::aba(p.model, p.data, p.xs.head(nv), p.xs.tail(nv), input(j, 1), kWorld);
      p.xs = k1 * half_h;  // stage 3, same time and input
      p.xs += x;
      k2.head(nv) = p.xs.tail(nv);
      k2.tail(nv) = pinocchio::aba(p.model, p.data, p.xs.head(nv), p.xs.tail(nv), p.u, kWorld);
      p.xs = k2 * h;  // stage 4 at ts + h
      p.xs += x;
      k3.head(nv) = p.xs.tail(nv);
      k3.tail(nv) = pinocchio::aba(p.model, p.data, p.xs.head(nv), p.xs.tail(nv), input(j, 2), kWorld);
      for (Eigen::Index i = 0; i < 2 * nv; ++i) {
        p.incr[i] = w[0] * k0[i] + w[1] * k1[i] + w[2] * k2[i] + w[3] * k3[i];
      }
      x += p.incr;
    }
    Py_END_ALLOW_THREADS;
    const double *xd = x.data();
    if (!(dot(xd + nv, nv) <= v_max2 && std::isfinite(dot(xd, 2 * nv)))) code = 2;
  }
  PyBuffer_Release(&xbuf);
  PyBuffer_Release(&tbuf);
  if (disturbed) PyBuffer_Release(&dbuf);
  return PyLong_FromLong(code);
}

PyMethodDef methods[] = {
    {"create", create, METH_O,
     "create(model: bytes) -> plant, from pin.Model.saveToString().encode()"},
    {"step", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(step)), METH_FASTCALL,
     "step(plant, x, tau, d, h, substeps, v_max2) -> 0 | 1 (bad torque) | 2 (diverging)"},
    {nullptr, nullptr, 0, nullptr}};

PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rk4",
                      "Optional compiled RK4 plant step (Pinocchio ABA) of stsmc_pin.simulate.",
                      -1, methods};

}  // namespace

#ifndef STSMC_PINOCCHIO_VERSION
#error "build with -DSTSMC_PINOCCHIO_VERSION=\"x.y.z\" (python -m stsmc_pin._build_rk4 does)"
#endif

// The module records the pinocchio it was built against: simulate.py uses it
// only with that same version (a stale build after an upgrade falls back).
PyMODINIT_FUNC PyInit__rk4(void) {
  PyObject *mod = PyModule_Create(&module);
  if (mod != nullptr &&
      PyModule_AddStringConstant(mod, "PINOCCHIO_VERSION", STSMC_PINOCCHIO_VERSION) < 0) {
    Py_DECREF(mod);
    return nullptr;
  }
  return mod;
}
