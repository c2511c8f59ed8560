// Pinocchio reference timing on the same 8 coordinates: prismatic x, y, z, revolute
// z, y, x (R0 = Rz Ry Rx), then the arm's revolute z, y; built from the same
// parameters.  argv: m0 m1 I0xx I0yy I0zz I0xy I0xz I0yz I1xx I1yy I1zz I1xy I1xz I1yz
// g mount(3) com(3) q(8, Pinocchio order) iters.  Prints M at q, then "<name> <ns>".
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

using namespace pinocchio;

static Eigen::Matrix3d sym(const double *a)
{
    Eigen::Matrix3d I;
    I << a[0], a[3], a[4], a[3], a[1], a[5], a[4], a[5], a[2];
    return I;
}

template <class F> static double best_ns(F f, int iters, int n)
{
    double best = 1e30;
    for (int rep = 0; rep < 7; ++rep) {
        auto t0 = std::chrono::steady_clock::now();
        for (int r = 0; r < iters; ++r)
            for (int i = 0; i < n; ++i)
                f(i);
        double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count()
                    / (double(iters) * n);
        best = ns < best ? ns : best;
    }
    return best;
}

int main(int argc, char **argv)
{
    if (argc < 30) {
        std::fprintf(stderr, "usage: see the header comment\n");
        return 2;
    }
    std::vector<double> a(argc - 1);
    for (int i = 1; i < argc; ++i)
        a[i - 1] = std::atof(argv[i]);
    const double m0 = a[0], m1 = a[1], g = a[14];
    const Eigen::Vector3d mount(a[15], a[16], a[17]), com(a[18], a[19], a[20]);
    Eigen::VectorXd q0(8);
    for (int i = 0; i < 8; ++i)
        q0[i] = a[21 + i];
    const int iters = int(a[29]);

    Model model;
    const SE3 id = SE3::Identity();
    JointIndex j = 0;
    j = model.addJoint(j, JointModelPX(), id, "x");
    j = model.addJoint(j, JointModelPY(), id, "y");
    j = model.addJoint(j, JointModelPZ(), id, "z");
    j = model.addJoint(j, JointModelRZ(), id, "yaw");
    j = model.addJoint(j, JointModelRY(), id, "pitch");
    j = model.addJoint(j, JointModelRX(), id, "roll");
    model.appendBodyToJoint(j, Inertia(m0, Eigen::Vector3d::Zero(), sym(&a[2])), id);
    j = model.addJoint(j, JointModelRZ(), SE3(Eigen::Matrix3d::Identity(), mount), "theta1");
    j = model.addJoint(j, JointModelRY(), id, "theta2");
    model.appendBodyToJoint(j, Inertia(m1, com, sym(&a[8])), id);
    model.gravity.linear(Eigen::Vector3d(0, 0, -g));
    Data data(model);

    crba(model, data, q0);
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    for (int r = 0; r < 8; ++r)
        for (int c = 0; c < 8; ++c)
            std::printf("%.17g%c", data.M(r, c), c == 7 ? '\n' : ' ');

    const int n = 512;
    std::mt19937 rng(12345);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    std::vector<Eigen::VectorXd> qs(n, Eigen::VectorXd(8)), vs(n, Eigen::VectorXd(8)), ts(n, Eigen::VectorXd(8));
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < 8; ++k) {
            qs[i][k] = 3.0 * U(rng);
            vs[i][k] = U(rng);
            ts[i][k] = 5.0 * U(rng);
        }
    volatile double sink = 0.0;
    std::printf("crba %.2f\n", best_ns([&](int i) { crba(model, data, qs[i]); sink = data.M(3, 3); }, iters, n));
    std::printf("nonLinearEffects %.2f\n",
                best_ns([&](int i) { nonLinearEffects(model, data, qs[i], vs[i]); sink = data.nle[3]; }, iters, n));
    std::printf("crba+nonLinearEffects %.2f\n", best_ns([&](int i) {
                    crba(model, data, qs[i]);
                    nonLinearEffects(model, data, qs[i], vs[i]);
                    sink = data.nle[3] + data.M(3, 3);
                }, iters, n));
    std::printf("aba %.2f\n", best_ns([&](int i) { aba(model, data, qs[i], vs[i], ts[i]); sink = data.ddq[3]; }, iters, n));
    (void)sink;
    return 0;
}
