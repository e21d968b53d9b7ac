#pragma once
/// @file The unit conversions of the whole project: SI inside, the paper's cm and degrees at the
/// edges (parameters, the API, reports).

namespace qbeam {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kRadPerDeg = kPi / 180.0;
inline constexpr double kDegPerRad = 180.0 / kPi;
inline constexpr double kMPerCm = 0.01;
inline constexpr double kCmPerM = 100.0;

}  // namespace qbeam
