// Pinocchio reference timing for any model of the format, built at run time from a text
// description on stdin (written by bench/run.py from the model file), so one binary serves
// every model.  Lines (whitespace-separated; '#' starts a comment line):
//   gravity G
//   joint TYPE px py pz [ax ay az]   a joint on the previous one (the first on the universe),
//                                     placed at translation p; TYPE: PX PY PZ RX RY RZ,
//                                     RU (revolute about the unit axis a), U (universal:
//                                     about a, then about b orthogonal to it; line
//                                     "joint U px py pz ax ay az bx by bz"), T (3-dof
//                                     translation), SZYX (spherical, ZYX Euler angles)
//   body m cx cy cz I00 I01 I02 I10 I11 I12 I20 I21 I22
//                                     inertia on the last joint: mass, CoM and inertia
//                                     about the CoM, in the joint frame
//   state q(nv) v(nv) tau(nv)        the check state (Pinocchio's coordinates)
//   time MS REPS                      each figure: best of REPS repetitions of ~MS ms
//   only NAME...                      time only these (the names printed below; default: all)
// Prints "M" and nv rows of M(q) (crba, LOCAL and WORLD conventions must agree), "nle" and
// "ddq" rows at the state (aba in both conventions), then the derivatives at the state, each
// matrix on one line, row-major: "ddq_dq", "ddq_dv", "Minv" (computeABADerivatives; the
// other way, aba in the WORLD convention then computeABADerivatives(model, data), which
// reuses aba's quantities, must agree), "tau" (rnea at q, v, ddq) and "dtau_dq", "dtau_dv",
// "dtau_da" (computeRNEADerivatives at q, v, ddq), then "<name> <ns per call>" lines.
// computeAllTerms (M and nle in one pass, with the Jacobians, CoM, ... besides) is timed
// next to crba + nonLinearEffects as the other way to get M and the bias; its M and nle are
// checked against those of crba and nonLinearEffects first.
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

using namespace pinocchio;

static double elapsed_ns(std::chrono::steady_clock::time_point t0)
{
    return std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
}

// ns per call of f(i), i over n states: best of reps repetitions of ~ms milliseconds each.
template <class F> static double best_ns(F f, int n, double ms, int reps)
{
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < n; ++i)     // warm-up and calibration pass
        f(i);
    const double pass = elapsed_ns(t0);
    const int iters = std::max(1, int(std::ceil(ms * 1e6 / std::max(pass, 1.0))));
    double best = 1e30;
    for (int rep = 0; rep < reps; ++rep) {
        t0 = std::chrono::steady_clock::now();
        for (int r = 0; r < iters; ++r)
            for (int i = 0; i < n; ++i)
                f(i);
        const double ns = elapsed_ns(t0) / (double(iters) * n);
        best = ns < best ? ns : best;
    }
    return best;
}

static void fail(const std::string &msg)
{
    std::fprintf(stderr, "pinocchio_bench: %s\n", msg.c_str());
    std::exit(2);
}

static void print_row(const char *name, const Eigen::VectorXd &v)
{
    std::printf("%s", name);
    for (Eigen::Index i = 0; i < v.size(); ++i)
        std::printf(" %.17g", v[i]);
    std::printf("\n");
}

// A matrix on one line, row-major; symmetric: only its upper triangle is filled (crba, Minv).
static void print_matrix(const char *name, Eigen::MatrixXd A, bool symmetric = false)
{
    if (symmetric)
        A.triangularView<Eigen::StrictlyLower>() = A.transpose().triangularView<Eigen::StrictlyLower>();
    std::printf("%s", name);
    for (Eigen::Index r = 0; r < A.rows(); ++r)
        for (Eigen::Index c = 0; c < A.cols(); ++c)
            std::printf(" %.17g", A(r, c));
    std::printf("\n");
}

static double max_abs(const Eigen::MatrixXd &A) { return A.cwiseAbs().maxCoeff(); }

int main()
{
    Model model;
    JointIndex j = 0;
    double ms = 20.0;
    int reps = 7;
    std::vector<double> state;
    std::set<std::string> only;
    std::string line;
    while (std::getline(std::cin, line)) {
        std::istringstream in(line);
        std::string key;
        if (!(in >> key) || key[0] == '#')
            continue;
        if (key == "gravity") {
            double g;
            in >> g;
            model.gravity.linear(Eigen::Vector3d(0, 0, -g));
        } else if (key == "joint") {
            std::string type;
            Eigen::Vector3d p, a(0, 0, 0);
            in >> type >> p[0] >> p[1] >> p[2];
            const SE3 placement(Eigen::Matrix3d::Identity(), p);
            const std::string name = "j" + std::to_string(model.njoints);
            if (type == "PX")
                j = model.addJoint(j, JointModelPX(), placement, name);
            else if (type == "PY")
                j = model.addJoint(j, JointModelPY(), placement, name);
            else if (type == "PZ")
                j = model.addJoint(j, JointModelPZ(), placement, name);
            else if (type == "RX")
                j = model.addJoint(j, JointModelRX(), placement, name);
            else if (type == "RY")
                j = model.addJoint(j, JointModelRY(), placement, name);
            else if (type == "RZ")
                j = model.addJoint(j, JointModelRZ(), placement, name);
            else if (type == "T")
                j = model.addJoint(j, JointModelTranslation(), placement, name);
            else if (type == "SZYX")
                j = model.addJoint(j, JointModelSphericalZYX(), placement, name);
            else if (type == "RU") {
                in >> a[0] >> a[1] >> a[2];
                j = model.addJoint(j, JointModelRevoluteUnaligned(a), placement, name);
            } else if (type == "U") {
                Eigen::Vector3d b;
                in >> a[0] >> a[1] >> a[2] >> b[0] >> b[1] >> b[2];
                if (std::abs(a.dot(b)) > 1e-15)
                    fail("a universal joint needs orthogonal axes");
                j = model.addJoint(j, JointModelUniversal(a, b), placement, name);
            } else
                fail("unknown joint type " + type);
        } else if (key == "body") {
            double m, v[12];
            in >> m;
            for (double &x : v)
                in >> x;
            Eigen::Matrix3d I;
            I << v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11];
            if (j == 0)
                fail("body before the first joint");
            model.appendBodyToJoint(j, Inertia(m, Eigen::Vector3d(v[0], v[1], v[2]), I), SE3::Identity());
        } else if (key == "state") {
            double x;
            while (in >> x)
                state.push_back(x);
        } else if (key == "time") {
            in >> ms >> reps;
        } else if (key == "only") {
            std::string name;
            while (in >> name)
                only.insert(name);
            in.clear();
        } else
            fail("unknown line: " + line);
        if (in.fail() && key != "state")
            fail("malformed line: " + line);
    }
    const int nv = model.nv;
    if (model.nq != nv)
        fail("nq != nv");
    if (int(state.size()) != 3 * nv)
        fail("state needs q, v, tau of size nv = " + std::to_string(nv));
    Data data(model);
    const Eigen::VectorXd q0 = Eigen::Map<Eigen::VectorXd>(state.data(), nv),
                          v0 = Eigen::Map<Eigen::VectorXd>(state.data() + nv, nv),
                          t0 = Eigen::Map<Eigen::VectorXd>(state.data() + 2 * nv, nv);

    // The check state: M from both crba conventions, nle, ddq from both aba conventions.
    crba(model, data, q0, Convention::LOCAL);
    Eigen::MatrixXd M = data.M;
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
    crba(model, data, q0, Convention::WORLD);
    Eigen::MatrixXd Mw = data.M;
    Mw.triangularView<Eigen::StrictlyLower>() = Mw.transpose().triangularView<Eigen::StrictlyLower>();
    if ((M - Mw).cwiseAbs().maxCoeff() > 1e-12 * (1.0 + M.cwiseAbs().maxCoeff()))
        fail("crba LOCAL and WORLD disagree");
    std::printf("M\n");
    for (int r = 0; r < nv; ++r)
        print_row("", M.row(r).transpose());
    const Eigen::VectorXd nle = nonLinearEffects(model, data, q0, v0);
    print_row("nle", nle);
    computeAllTerms(model, data, q0, v0);
    Eigen::MatrixXd Ma = data.M;
    Ma.triangularView<Eigen::StrictlyLower>() = Ma.transpose().triangularView<Eigen::StrictlyLower>();
    if ((M - Ma).cwiseAbs().maxCoeff() > 1e-12 * (1.0 + M.cwiseAbs().maxCoeff())
        || (nle - data.nle).cwiseAbs().maxCoeff() > 1e-12 * (1.0 + nle.cwiseAbs().maxCoeff()))
        fail("computeAllTerms disagrees with crba / nonLinearEffects");
    const Eigen::VectorXd ddq = aba(model, data, q0, v0, t0, Convention::LOCAL);
    const Eigen::VectorXd ddqw = aba(model, data, q0, v0, t0, Convention::WORLD);
    if ((ddq - ddqw).cwiseAbs().maxCoeff() > 1e-9 * (1.0 + ddq.cwiseAbs().maxCoeff()))
        fail("aba LOCAL and WORLD disagree");
    print_row("ddq", ddq);

    // The derivatives at the check state, both ways for the ABA's.
    computeABADerivatives(model, data, q0, v0, t0);
    const Eigen::MatrixXd ddq_dq = data.ddq_dq, ddq_dv = data.ddq_dv, Minv = data.Minv;
    aba(model, data, q0, v0, t0, Convention::WORLD);
    computeABADerivatives(model, data);
    const double dscale = 1.0 + max_abs(ddq_dq) + max_abs(ddq_dv);
    if (max_abs(data.ddq_dq - ddq_dq) > 1e-9 * dscale || max_abs(data.ddq_dv - ddq_dv) > 1e-9 * dscale
        || max_abs(Eigen::MatrixXd(data.Minv.triangularView<Eigen::Upper>()) - Eigen::MatrixXd(Minv.triangularView<Eigen::Upper>()))
               > 1e-9 * (1.0 + max_abs(Minv)))
        fail("computeABADerivatives after aba disagrees with computeABADerivatives(q, v, tau)");
    print_matrix("ddq_dq", ddq_dq);
    print_matrix("ddq_dv", ddq_dv);
    print_matrix("Minv", Minv, true);
    print_row("tau", rnea(model, data, q0, v0, ddq));
    computeRNEADerivatives(model, data, q0, v0, ddq);
    print_matrix("dtau_dq", data.dtau_dq);
    print_matrix("dtau_dv", data.dtau_dv);
    print_matrix("dtau_da", data.M, true);

    // 512 random states, the ranges of bench/c_driver.c.
    const int n = 512;
    std::mt19937 rng(12345);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    std::vector<Eigen::VectorXd> qs(n, Eigen::VectorXd(nv)), vs(n, Eigen::VectorXd(nv)), ts(n, Eigen::VectorXd(nv));
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < nv; ++k) {
            qs[i][k] = 3.0 * U(rng);
            vs[i][k] = U(rng);
            ts[i][k] = 5.0 * U(rng);
        }
    volatile double sink = 0.0;
    const auto want = [&](const char *name) { return only.empty() || only.count(name) > 0; };
    // "<name> <ns per call>" of f over the states, if the name is wanted (-1: not timed)
    const auto timed = [&](const char *name, auto f) {
        if (!want(name))
            return -1.0;
        const double ns = best_ns(f, n, ms, reps);
        std::printf("%s %.2f\n", name, ns);
        return ns;
    };
    const double crba_local = timed("crba_LOCAL", [&](int i) { crba(model, data, qs[i], Convention::LOCAL); sink = data.M(3, 3); });
    const double crba_world = timed("crba_WORLD", [&](int i) { crba(model, data, qs[i], Convention::WORLD); sink = data.M(3, 3); });
    const Convention cc = crba_local <= crba_world ? Convention::LOCAL : Convention::WORLD;
    timed("nonLinearEffects", [&](int i) { nonLinearEffects(model, data, qs[i], vs[i]); sink = data.nle[3]; });
    timed("crba+nonLinearEffects", [&](int i) {
        crba(model, data, qs[i], cc);
        nonLinearEffects(model, data, qs[i], vs[i]);
        sink = data.nle[3] + data.M(3, 3);
    });
    timed("computeAllTerms", [&](int i) {
        computeAllTerms(model, data, qs[i], vs[i]);
        sink = data.nle[3] + data.M(3, 3);
    });
    timed("aba_LOCAL", [&](int i) { aba(model, data, qs[i], vs[i], ts[i], Convention::LOCAL); sink = data.ddq[3]; });
    timed("aba_WORLD", [&](int i) { aba(model, data, qs[i], vs[i], ts[i], Convention::WORLD); sink = data.ddq[3]; });
    // The derivatives: the ABA's in one call, or after aba (reusing its quantities); the RNEA's
    // at the same states with tau read as accelerations.
    timed("computeABADerivatives", [&](int i) {
        computeABADerivatives(model, data, qs[i], vs[i], ts[i]);
        sink = data.ddq_dq(3, 3) + data.ddq_dv(3, 3) + data.Minv(3, 3);
    });
    timed("aba+computeABADerivatives", [&](int i) {
        aba(model, data, qs[i], vs[i], ts[i], Convention::WORLD);
        computeABADerivatives(model, data);
        sink = data.ddq_dq(3, 3) + data.ddq_dv(3, 3) + data.Minv(3, 3);
    });
    timed("rnea", [&](int i) { rnea(model, data, qs[i], vs[i], ts[i]); sink = data.tau[3]; });
    timed("computeRNEADerivatives", [&](int i) {
        computeRNEADerivatives(model, data, qs[i], vs[i], ts[i]);
        sink = data.dtau_dq(3, 3) + data.dtau_dv(3, 3);
    });
    (void)sink;
    return 0;
}
