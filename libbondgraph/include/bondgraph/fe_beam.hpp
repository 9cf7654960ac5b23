#pragma once
/// @file
/// A finite-element Euler–Bernoulli beam as a bond graph of multiport fields: each element a
/// 4-port C-field (the cubic Hermite element stiffness) and a 4-port I-field (its consistent or
/// lumped mass), joined at the nodes by 1-junctions of the nodal velocities (transverse ẇ and
/// rotation θ̇). See docs/equations.md, "Fields".
///
/// Element e (1-based) spans nodes e − 1 and e with length l = L/n; its ports are, in order,
/// w1, th1, w2, th2 (the transverse displacement and the rotation at its left and right node),
/// and its matrices are the classical ones:
///
///     K = EI/l³ [ 12   6l  −12   6l ;  6l  4l²  −6l  2l² ; −12 −6l  12  −6l ;  6l  2l²  −6l  4l² ]
///     M = m'l/420 [ 156 22l 54 −13l ; 22l 4l² 13l −3l² ; 54 13l 156 −22l ; −13l −3l² −22l 4l² ]
///
/// (consistent), or the HRZ-lumped diagonal m'l · diag(1/2, l²/78, 1/2, l²/78) (the consistent
/// diagonal scaled to the element's mass). K is positive semidefinite with the two rigid-body
/// motions as its null space, so each element's four port displacements are states of which
/// two combinations never change (zero eigenvalues of A, apart from the beam's own modes).

#include <cstdint>
#include <string>
#include <vector>

#include "bondgraph/bond_graph.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph {

/// The element mass matrix.
enum class BeamMassMatrix : std::uint8_t {
  kConsistent,  ///< the consistent (Hermite) mass: frequencies converge as h⁴
  kLumped,      ///< HRZ lumping, diagonal: frequencies converge as h²
};

/// How the element masses enter the bond graph.
enum class BeamMassAssembly : std::uint8_t {
  /// One 4-port I-field per element, like the stiffness. Where two elements meet, one field's
  /// ports take integral causality and the other's derivative causality. Causality gives every
  /// other field integral causality on all its ports, so that the fields between are wholly in
  /// derivative causality: their momenta follow their neighbours' velocities and nothing is
  /// passed along the beam. (A field in mixed causality at each node instead would pass the
  /// nodal velocities on through M_aa⁻¹ M_ad, whose spectral radius for the consistent mass is
  /// 1.77, and rounding would grow as 1.77ⁿ; the derivation refuses such chains.)
  kElementFields,
  /// One I-field of all 2(n + 1) nodal degrees of freedom with the assembled (banded) mass
  /// matrix: every port in integral causality, the states the nodal momenta M v, and the
  /// equations as well conditioned as the mass matrix. The default.
  kAssembled,
};

/// How the beam's ends are held; a held degree of freedom is an Sf of zero flow on its node.
enum class BeamSupport : std::uint8_t {
  kFree,             ///< free–free: two rigid-body modes
  kSimplySupported,  ///< w = 0 at both ends, rotations free
  kCantilever,       ///< w = θ = 0 at x = 0, free at x = L
};

/// A uniform beam, its mesh and the names of what add_fe_beam() adds.
struct FeBeamOptions {
  int elements = 10;                 ///< n ≥ 1
  Expr length = Expr(10.0);          ///< [m] L, a number or an expression over parameters
  Expr EI = Expr(1.05e8);            ///< [N m²] flexural rigidity
  Expr mass_per_length = Expr(435);  ///< [kg/m] m' = ρA
  BeamMassMatrix mass = BeamMassMatrix::kConsistent;
  BeamMassAssembly assembly = BeamMassAssembly::kAssembled;
  BeamSupport support = BeamSupport::kFree;
  /// Names: junctions `<prefix>_w<i>`, `<prefix>_th<i>` for node i = 0..n; fields
  /// `<prefix>_K<e>` (C) for element e = 1..n, and the mass `<prefix>_M` (assembled, ports
  /// w0, th0, ..., wn, thn) or `<prefix>_M<e>` (element fields); supports
  /// `<prefix>_fix_w<i>`, `<prefix>_fix_th<i>` (Sf).
  std::string prefix = "beam";
};

/// The 4 × 4 element stiffness over expressions (ports w1, th1, w2, th2) [N/m, N, N m].
[[nodiscard]] std::vector<std::vector<Expr>> beam_element_stiffness(const Expr& EI,
                                                                    const Expr& length);
/// The 4 × 4 element mass matrix [kg, kg m, kg m²].
[[nodiscard]] std::vector<std::vector<Expr>> beam_element_mass(const Expr& mass_per_length,
                                                               const Expr& length,
                                                               BeamMassMatrix kind);
/// Adds the beam to `builder`: its junctions, fields, bonds and supports, named as
/// FeBeamOptions::prefix says. Parameters that the expressions read must be added to the builder
/// by the caller. Throws Error for fewer than one element.
void add_fe_beam(BondGraphBuilder& builder, const FeBeamOptions& options);

/// The junction names of node i's degrees of freedom: {"<prefix>_w<i>", "<prefix>_th<i>"}.
[[nodiscard]] std::vector<std::string> fe_beam_node_junctions(const FeBeamOptions& options,
                                                              int node);

}  // namespace bondgraph
