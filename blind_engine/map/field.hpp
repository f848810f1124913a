// A DistanceField (blind_engine/map/distance_field.py) for compiled code: its point queries
// and threshold decisions, mirroring the numpy definitions there (the nearest voxel centre's
// value, the float32 value-and-gradient table, and the exact distance to the closest of the 8
// surrounding centres' nearest voxel boxes of the other kind).
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace blind {

namespace py = pybind11;
using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Floats = py::array_t<float, py::array::c_style | py::array::forcecast>;
using Ints = py::array_t<long long, py::array::c_style | py::array::forcecast>;

// half a voxel's diagonal, in voxels: distance_field.HALF_DIAGONAL
constexpr double kHalfDiagonal = 0.87;

// Euclidean norm of a 3-vector, summed as numpy's einsum sums three contiguous terms
// ((x^2 + z^2) + y^2), so that code mirroring np.sqrt(np.einsum(...)) has its last bit too
inline double einsum_norm(const double d[3]) {
  return std::sqrt((d[0] * d[0] + d[2] * d[2]) + d[1] * d[1]);
}

// a DistanceField's arrays: centre values (n,), nearest other-kind centres (n, 3) and the
// value-and-gradient table (n, 4) (both empty when the grid holds one kind only), first and last
// centre, shape, voxel size, padding bound
struct Field {
  Doubles values, nearest;
  Floats table;
  double first[3], upper[3], res, padding;
  long long shape[3], strides[3];
  bool mixed;

  Field(Doubles values_, Doubles nearest_, Floats table_, Doubles first_, Doubles upper_,
        Ints shape_, double res_, double padding_)
      : values(values_), nearest(nearest_), table(table_), res(res_), padding(padding_) {
    auto f = first_.unchecked<1>();
    auto u = upper_.unchecked<1>();
    auto s = shape_.unchecked<1>();
    for (int a = 0; a < 3; ++a) {
      first[a] = f(a);
      upper[a] = u(a);
      shape[a] = s(a);
    }
    strides[0] = shape[1] * shape[2];
    strides[1] = shape[2];
    strides[2] = 1;
    mixed = nearest.size() > 0;
  }

  // exact signed distance at p inside the padded grid, and its gradient in grad (if given)
  double exact(const double p[3], double* grad = nullptr) const {
    const double* v = values.data();
    const double* near = nearest.data();
    const double h = 0.5 * res;
    long long own = 0, base[3];
    for (int a = 0; a < 3; ++a) {
      double u = (p[a] - first[a]) / res;
      long long r = std::llround(std::nearbyint(u));
      own += std::clamp<long long>(r, 0, shape[a] - 1) * strides[a];
      base[a] = std::clamp<long long>(static_cast<long long>(std::floor(u)), 0,
                                      std::max<long long>(shape[a] - 2, 0));
    }
    const bool inside = v[own] < 0;
    double best = std::numeric_limits<double>::infinity(), closest[3] = {0, 0, 0};
    for (int corner = 0; corner < 8; ++corner) {
      long long c[3] = {base[0] + ((corner >> 2) & 1), base[1] + ((corner >> 1) & 1),
                        base[2] + (corner & 1)};
      long long flat = c[0] * strides[0] + c[1] * strides[1] + c[2] * strides[2];
      const bool same = (v[flat] < 0) == inside;
      double d = 0.0, point[3];
      for (int a = 0; a < 3; ++a) {
        double centre = same ? near[3 * flat + a] : first[a] + c[a] * res;
        point[a] = std::min(std::max(p[a], centre - h), centre + h);
        d += (p[a] - point[a]) * (p[a] - point[a]);
      }
      if (d < best) {
        best = d;
        std::copy(point, point + 3, closest);
      }
    }
    const double dist = std::sqrt(best), sign = inside ? -1.0 : 1.0;
    if (grad)
      for (int a = 0; a < 3; ++a) grad[a] = sign * (p[a] - closest[a]) / std::max(dist, 1e-12);
    return sign * dist;
  }

  // DistanceField.query at one point: a lower bound and no gradient where the nearest centre's
  // bound reaches `near`, the table's first-order value where it reaches `refine`, else exact;
  // outside the padded grid the padding bound and the direction away from the grid
  double query(const double p[3], double near, double refine, double grad[3]) const {
    double clamped[3], gap[3], outside = 0.0;
    for (int a = 0; a < 3; ++a) {
      clamped[a] = std::min(std::max(p[a], first[a]), upper[a]);
      gap[a] = p[a] - clamped[a];
      outside += gap[a] * gap[a];
    }
    outside = std::sqrt(outside);
    for (int a = 0; a < 3; ++a) grad[a] = gap[a] / std::max(outside, 1e-300);
    if (!mixed || outside > 0) return padding + outside;
    long long u[3], flat = 0;
    for (int a = 0; a < 3; ++a) {
      u[a] = std::clamp<long long>(std::llround(std::nearbyint((clamped[a] - first[a]) / res)), 0,
                                   shape[a] - 1);
      flat += u[a] * strides[a];
    }
    const double bound = values.data()[flat] - kHalfDiagonal * res;
    if (bound >= near) {
      grad[0] = grad[1] = grad[2] = 0.0;
      return bound;
    }
    if (bound >= refine) {
      const float* row = table.data() + 4 * flat;
      double value = row[0];
      for (int a = 0; a < 3; ++a) {
        grad[a] = row[1 + a];
        value += grad[a] * (p[a] - first[a] - u[a] * res);
      }
      return value;
    }
    return exact(p, grad);
  }

  // DistanceField.lower_bound at one point: the nearest voxel centre's value less half a voxel
  // diagonal inside the padded grid, the padding bound plus the distance outside it
  double lower_bound(const double p[3]) const {
    double clamped[3], gap[3];
    for (int a = 0; a < 3; ++a) {
      clamped[a] = std::min(std::max(p[a], first[a]), upper[a]);
      gap[a] = p[a] - clamped[a];
    }
    const double outside = einsum_norm(gap);
    if (!mixed || outside > 0) return padding + outside;
    long long flat = 0;
    for (int a = 0; a < 3; ++a) {
      const double u = std::nearbyint((clamped[a] - first[a]) / res);
      const double last = static_cast<double>(shape[a] - 1);
      flat += static_cast<long long>(std::min(std::max(u, 0.0), last)) * strides[a];
    }
    return values.data()[flat] - kHalfDiagonal * res;
  }

  bool at_least(const double p[3], double threshold) const {
    double clamped[3], outside = 0.0;
    for (int a = 0; a < 3; ++a) {
      clamped[a] = std::min(std::max(p[a], first[a]), upper[a]);
      outside += (p[a] - clamped[a]) * (p[a] - clamped[a]);
    }
    outside = std::sqrt(outside);
    if (!mixed || outside > 0) return padding + outside >= threshold;
    long long flat = 0;
    for (int a = 0; a < 3; ++a) {
      long long r = std::llround(std::nearbyint((clamped[a] - first[a]) / res));
      flat += std::clamp<long long>(r, 0, shape[a] - 1) * strides[a];
    }
    const double centre = values.data()[flat], slack = kHalfDiagonal * res;
    if (centre - slack >= threshold) return true;
    if (centre + slack < threshold) return false;
    return exact(p) >= threshold;
  }
};

// a Field from DistanceField.arrays()
inline Field field_of(const py::tuple& f) {
  return Field(f[0].cast<Doubles>(), f[1].cast<Doubles>(), f[2].cast<Floats>(),
               f[3].cast<Doubles>(), f[4].cast<Doubles>(), f[5].cast<Ints>(), f[6].cast<double>(),
               f[7].cast<double>());
}

}  // namespace blind
