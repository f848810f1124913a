// The kinematic chain of SphereKinematics (blind_engine/robot/kinematics.py) for compiled code:
// each joint's placement in its parent, its axis, Rodrigues' rotation about it (or a slide along
// it) and the world Jacobian columns, replayed as the numpy code does.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace blind {

namespace py = pybind11;

inline void matmul(const double* a, const double* b, double* out) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      out[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
}

inline void matvec(const double* a, const double* v, double* out) {
  for (int r = 0; r < 3; ++r) out[r] = a[3 * r] * v[0] + a[3 * r + 1] * v[1] + a[3 * r + 2] * v[2];
}

struct Joint {
  long long parent, index;
  double rot[9], pos[3], axis[3], k[9], kk[9];
  bool prismatic;
};

// SphereKinematics.chain: parents, placement rotations and translations, velocity indices,
// axes, prismatic flags of joints 1..J-1 (joint 0, the base, is the origin)
class Chain {
 public:
  using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;
  using Ints = py::array_t<long long, py::array::c_style | py::array::forcecast>;

  Chain(Ints parents, Doubles rots, Doubles positions, Ints indices, Doubles axes,
        py::array_t<bool> prismatic) {
    auto p = parents.unchecked<1>();
    auto r = rots.unchecked<3>();
    auto t = positions.unchecked<2>();
    auto iv = indices.unchecked<1>();
    auto ax = axes.unchecked<2>();
    auto pr = prismatic.unchecked<1>();
    for (py::ssize_t j = 0; j < p.shape(0); ++j) {
      Joint joint{};
      joint.parent = p(j);
      joint.index = iv(j);
      joint.prismatic = pr(j);
      for (int a = 0; a < 3; ++a) {
        joint.pos[a] = t(j, a);
        joint.axis[a] = ax(j, a);
        for (int b = 0; b < 3; ++b) joint.rot[3 * a + b] = r(j, a, b);
      }
      const double* w = joint.axis;
      double k[9] = {0, -w[2], w[1], w[2], 0, -w[0], -w[1], w[0], 0};
      std::copy(k, k + 9, joint.k);
      matmul(k, k, joint.kk);
      joints_.push_back(joint);
    }
  }

  std::size_t joints() const { return joints_.size() + 1; }

  // joint placements rot (joints x 9) and pos (joints x 3) at configuration q; with jv and jw
  // (3 x nv each, row-major, zeroed by the caller) the world Jacobian columns too
  void forward(const double* q, double* rot, double* pos, double* jv = nullptr,
               double* jw = nullptr, long long nv = 0) const {
    std::fill(rot, rot + 9, 0.0);
    rot[0] = rot[4] = rot[8] = 1.0;
    pos[0] = pos[1] = pos[2] = 0.0;
    for (std::size_t c = 0; c < joints_.size(); ++c) {
      const Joint& jt = joints_[c];
      const double* pr = rot + 9 * jt.parent;
      double base[9], shift[3], axis[3];
      matmul(pr, jt.rot, base);
      matvec(pr, jt.pos, shift);
      matvec(base, jt.axis, axis);
      double* rj = rot + 9 * (c + 1);
      double* pj = pos + 3 * (c + 1);
      const double angle = q[jt.index];
      for (int a = 0; a < 3; ++a) pj[a] = pos[3 * jt.parent + a] + shift[a];
      if (jt.prismatic) {
        std::copy(base, base + 9, rj);
        for (int a = 0; a < 3; ++a) pj[a] += axis[a] * angle;
        if (jv)
          for (int a = 0; a < 3; ++a) jv[a * nv + jt.index] = axis[a];
      } else {
        double turn[9];
        const double s = std::sin(angle), co = 1.0 - std::cos(angle);
        for (int e = 0; e < 9; ++e) turn[e] = (e % 4 == 0 ? 1.0 : 0.0) + s * jt.k[e] + co * jt.kk[e];
        matmul(base, turn, rj);
        if (jv) {
          const double cross[3] = {pj[1] * axis[2] - pj[2] * axis[1],
                                   pj[2] * axis[0] - pj[0] * axis[2],
                                   pj[0] * axis[1] - pj[1] * axis[0]};
          for (int a = 0; a < 3; ++a) {
            jv[a * nv + jt.index] = cross[a];
            jw[a * nv + jt.index] = axis[a];
          }
        }
      }
    }
  }

  // centres (n x 3) of points fixed at local (n x 3) in joints' frames
  static void place(const double* rot, const double* pos, const long long* joint,
                    const double* local, py::ssize_t n, double* out) {
    for (py::ssize_t s = 0; s < n; ++s) {
      double c[3];
      matvec(rot + 9 * joint[s], local + 3 * s, c);
      for (int a = 0; a < 3; ++a) out[3 * s + a] = c[a] + pos[3 * joint[s] + a];
    }
  }

 private:
  std::vector<Joint> joints_;
};

}  // namespace blind
