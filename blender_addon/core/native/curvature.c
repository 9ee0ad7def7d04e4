/*
 * The curvature tensors' pieces (curvature.py, mesh.py), in C.
 */

#include "rk_internal.h"

/*
 * One Jacobi rotation of two symmetric 3x3s at once (a tensor in each lane)
 * in the plane (p, q), o the third index, given by its entries' addresses:
 * apq to zero, or set to zero where it is below the round-off of both
 * diagonal entries (it moves no eigenvalue); a lane whose apq is zero is
 * left as it is. Both ways of t (0.5 / theta where theta^2 would overflow)
 * are computed and each lane's taken by a select, so the two square roots
 * and three divisions of a rotation serve two tensors; every lane's
 * operations are those of one tensor rotated alone, -t by the sign bit
 * (a branch on theta's sign is a coin toss).
 */
RK_INLINE void jacobi_rotate_two(rk_two *app_, rk_two *aqq_, rk_two *apq_, rk_two *aop_, rk_two *aoq_)
{
    const rk_two zero = RK_TWO_SET(0.0), one = RK_TWO_SET(1.0);
    const rk_two apq = *apq_, app = *app_, aqq = *aqq_;
    const rk_mask none = RK_TWO_EQ(apq, zero);
    const rk_two aapp = RK_TWO_ABS(app), aaqq = RK_TWO_ABS(aqq), k = RK_TWO_MUL(RK_TWO_SET(1e3), RK_TWO_ABS(apq));
    const rk_mask small = RK_MASK_AND(RK_TWO_EQ(RK_TWO_ADD(aapp, k), aapp), RK_TWO_EQ(RK_TWO_ADD(aaqq, k), aaqq));
    const rk_mask keep = RK_MASK_OR(none, small);
    const rk_two theta = RK_TWO_DIV(RK_TWO_SUB(aqq, app), RK_TWO_MUL(RK_TWO_SET(2.0), apq));
    const rk_two at = RK_TWO_ABS(theta);
    rk_two t = RK_TWO_DIV(one, RK_TWO_ADD(at, RK_TWO_SQRT(RK_TWO_ADD(RK_TWO_MUL(theta, theta), one))));
    t = RK_TWO_NEG_WHERE(RK_TWO_LT(theta, zero), t);
    t = RK_TWO_SELECT(RK_TWO_GT(at, RK_TWO_SET(1e150)), RK_TWO_DIV(RK_TWO_SET(0.5), theta), t);
    const rk_two c = RK_TWO_DIV(one, RK_TWO_SQRT(RK_TWO_ADD(RK_TWO_MUL(t, t), one))), s = RK_TWO_MUL(t, c);
    const rk_two tapq = RK_TWO_MUL(t, apq);
    *app_ = RK_TWO_SELECT(keep, app, RK_TWO_SUB(app, tapq));
    *aqq_ = RK_TWO_SELECT(keep, aqq, RK_TWO_ADD(aqq, tapq));
    *apq_ = RK_TWO_SELECT(none, apq, zero);
    const rk_two aop = *aop_, aoq = *aoq_;
    *aop_ = RK_TWO_SELECT(keep, aop, RK_TWO_SUB(RK_TWO_MUL(c, aop), RK_TWO_MUL(s, aoq)));
    *aoq_ = RK_TWO_SELECT(keep, aoq, RK_TWO_ADD(RK_TWO_MUL(s, aop), RK_TWO_MUL(c, aoq)));
}

/* Pairs of tensors diagonalised side by side: see rk_curvature_magnitudes. */
#define RK_JACOBI_PAIRS 4

/*
 * C(v) / (D / 2) of tensors [begin, end) (6 upper-triangle entries each): the sum of the
 * two largest eigenvalue magnitudes, i.e. |k1| + |k2| with the normal's
 * eigenvalue (the one nearest zero) dropped (spec §2).
 *
 * Cyclic Jacobi rotations: unlike the closed form (the roots of the
 * characteristic cubic through acos), whose error grows to sqrt(ulp) near
 * the repeated eigenvalues of a sphere, Jacobi's eigenvalues are exact to a
 * few ulp of the tensor's norm, as LAPACK's, and it needs no library.
 *
 * A rotation is a chain of two square roots and three divisions, each
 * waiting on the one before, and a tensor's rotations wait on each other:
 * several tensors rotated in turn keep several chains in flight, and two
 * lanes share each instruction. Four pairs (eight tensors): 0.74 times the
 * time of four tensors one lane each on Armadillo's tensors (two pairs:
 * 1.1, three 0.87, eight 0.75); four tensors in turn had been 0.41 times
 * one at a time. A tensor whose off-diagonal
 * entries are all zero is left as it is by every later sweep, so each
 * result is the one of its own sweeps, bit for bit, whichever tensors share
 * its group (and the zeros that pad the last).
 */
RK_EXPORT void rk_curvature_magnitudes(int64_t begin, int64_t end, const double *tensors, double *out)
{
    for (int64_t i = begin; i < end; i += 2 * RK_JACOBI_PAIRS) {
        const int64_t lanes = end - i < 2 * RK_JACOBI_PAIRS ? end - i : 2 * RK_JACOBI_PAIRS;
        rk_two m[RK_JACOBI_PAIRS][6]; /* a00 a01 a02 a11 a12 a22, two tensors each */
        for (int k = 0; k < RK_JACOBI_PAIRS; k++)
            for (int c = 0; c < 6; c++)
                m[k][c] = RK_TWO_MAKE(2 * k < lanes ? tensors[6 * (i + 2 * k) + c] : 0.0,
                                      2 * k + 1 < lanes ? tensors[6 * (i + 2 * k + 1) + c] : 0.0);
        for (int sweep = 0; sweep < 64; sweep++) {
            int done = 1;
            for (int k = 0; k < RK_JACOBI_PAIRS; k++) {
                const rk_two off = RK_TWO_ADD(RK_TWO_ADD(RK_TWO_ABS(m[k][1]), RK_TWO_ABS(m[k][2])), RK_TWO_ABS(m[k][4]));
                done &= RK_TWO_LO(off) == 0.0 && RK_TWO_HI(off) == 0.0;
            }
            if (done) break;
            for (int k = 0; k < RK_JACOBI_PAIRS; k++) jacobi_rotate_two(&m[k][0], &m[k][3], &m[k][1], &m[k][2], &m[k][4]);
            for (int k = 0; k < RK_JACOBI_PAIRS; k++) jacobi_rotate_two(&m[k][0], &m[k][5], &m[k][2], &m[k][1], &m[k][4]);
            for (int k = 0; k < RK_JACOBI_PAIRS; k++) jacobi_rotate_two(&m[k][3], &m[k][5], &m[k][4], &m[k][1], &m[k][2]);
        }
        for (int k = 0; k < lanes; k++) {
            const rk_two *mk = m[k / 2];
            const double e0 = fabs(k % 2 ? RK_TWO_HI(mk[0]) : RK_TWO_LO(mk[0]));
            const double e1 = fabs(k % 2 ? RK_TWO_HI(mk[3]) : RK_TWO_LO(mk[3]));
            const double e2 = fabs(k % 2 ? RK_TWO_HI(mk[5]) : RK_TWO_LO(mk[5]));
            const double lo = e0 < e1 ? (e0 < e2 ? e0 : e2) : (e1 < e2 ? e1 : e2);
            /* The two largest of three: the total less the smallest, summed without it. */
            out[i + k] = lo == e0 ? e1 + e2 : (lo == e1 ? e0 + e2 : e0 + e1);
        }
    }
}

/*
 * Unit normal of face f into nrm (zero where its double area is at most
 * tiny2 or not finite, then returns 1): mesh.face_normals, operation for
 * operation, with the flipped faces' normals negated.
 */
static int face_normal(const double *pos, const int64_t *faces, const uint8_t *flip, double tiny2,
                       int64_t f, double *nrm)
{
    const double *p0 = pos + 3 * faces[3 * f], *p1 = pos + 3 * faces[3 * f + 1],
                 *p2 = pos + 3 * faces[3 * f + 2];
    const double ax = p1[0] - p0[0], ay = p1[1] - p0[1], az = p1[2] - p0[2];
    const double bx = p2[0] - p0[0], by = p2[1] - p0[1], bz = p2[2] - p0[2];
    double cx = ay * bz;
    cx -= az * by;
    double cy = az * bx;
    cy -= ax * bz;
    double cz = ax * by;
    cz -= ay * bx;
    double nn = cx * cx;
    nn += cy * cy;
    nn += cz * cz;
    const double norm = sqrt(nn);
    if (norm <= tiny2 || !isfinite(norm)) {
        nrm[0] = nrm[1] = nrm[2] = 0.0;
        return 1;
    }
    const double sign = flip[f] ? -1.0 : 1.0;
    nrm[0] = sign * (cx / norm);
    nrm[1] = sign * (cy / norm);
    nrm[2] = sign * (cz / norm);
    return 0;
}

/*
 * Faces [f_begin, f_end): their unit normals (M, 3) and bad (M), the faces
 * whose normal does not count: degenerate (double area at most tiny2, of
 * the mesh's scale), or, where ref is not NULL (the reference positions,
 * ref_tiny2 their threshold), turned by 60 degrees or more against it
 * (mesh.FOLD_COS). Ranges are independent, for threads.
 */
RK_EXPORT void rk_face_normals(int64_t f_begin, int64_t f_end, const double *pos, const double *ref,
                               const int64_t *faces, const uint8_t *flip, double tiny2, double ref_tiny2,
                               double *normals, uint8_t *bad)
{
    for (int64_t f = f_begin; f < f_end; f++) {
        double *nf = normals + 3 * f;
        bad[f] = (uint8_t)face_normal(pos, faces, flip, tiny2, f, nf);
        if (ref != NULL) {
            double nr[3];
            face_normal(ref, faces, flip, ref_tiny2, f, nr);
            double dot = nf[0] * nr[0];
            dot += nf[1] * nr[1];
            dot += nf[2] * nr[2];
            if (dot < 0.5) bad[f] = 1;
        }
    }
}

/*
 * Edges [e_begin, e_end): beta(e) |e| e_hat e_hat^T as (E, 6) upper
 * triangles (curvature.edge_tensors), beta by mesh.dihedral_angles from the
 * normals and bad of rk_face_normals; mepp2 picks beta = asin(sin theta)
 * over theta itself. edge_faces[e] is (-1, -1) or two faces.
 */
RK_EXPORT void rk_edge_tensors(int64_t e_begin, int64_t e_end, const double *pos, const int64_t *faces,
                               const int64_t *edges, const int64_t *edge_faces, const double *normals,
                               const uint8_t *bad, int32_t mepp2, double *out)
{
    for (int64_t e = e_begin; e < e_end; e++) {
        const int64_t a = edges[2 * e], b = edges[2 * e + 1];
        const int64_t f0 = edge_faces[2 * e], f1 = edge_faces[2 * e + 1];
        double beta = 0.0;
        if (f0 >= 0 && !bad[f0] && !bad[f1]) {
            const double *n0 = normals + 3 * f0, *n1 = normals + 3 * f1;
            /* The far vertex first: its loads (faces, then positions) are the loop's slowest, begun before atan. */
            const int64_t far = faces[3 * f1] + faces[3 * f1 + 1] + faces[3 * f1 + 2] - a - b;
            double side = n0[0] * (pos[3 * far] - pos[3 * a]);
            side += n0[1] * (pos[3 * far + 1] - pos[3 * a + 1]);
            side += n0[2] * (pos[3 * far + 2] - pos[3 * a + 2]);
            double cosv = n0[0] * n1[0];
            cosv += n0[1] * n1[1];
            cosv += n0[2] * n1[2];
            double cx = n0[1] * n1[2];
            cx -= n0[2] * n1[1];
            double cy = n0[2] * n1[0];
            cy -= n0[0] * n1[2];
            double cz = n0[0] * n1[1];
            cz -= n0[1] * n1[0];
            double ss = cx * cx;
            ss += cy * cy;
            ss += cz * cz;
            const double sn = sqrt(ss);
            /*
             * theta = atan2(sn, cos) in [0, pi]; mepp2's asin(sin theta) is
             * atan2(sn, |cos|). Below 0.98 (sn < 1.5 |cos|: nearly every edge
             * of a smooth mesh) atan(sn / |cos|) is either to round-off (asin's
             * condition number is at most 1.8 there) at a third of the cost of
             * atan2, sin and asin; nearer pi / 2 asin(sin theta) loses digits,
             * and numpy's very operations are kept.
             */
            const double ac = fabs(cosv);
            int reduced = 0; /* angle is already asin(sin theta) */
            double angle;
            if (sn < 1.5 * ac && (cosv > 0.0 || mepp2)) {
                angle = atan(sn / ac);
                reduced = mepp2;
            } else {
                angle = atan2(sn, cosv);
            }
            /* Convex: the far vertex below the first face. -angle by its sign bit: a branch here is a coin toss. */
            uint64_t bits;
            memcpy(&bits, &angle, sizeof bits);
            bits ^= (uint64_t)(side > 0) << 63;
            memcpy(&beta, &bits, sizeof beta);
            if (mepp2 && !reduced) beta = asin(sin(beta));
        }
        const double vx = pos[3 * b] - pos[3 * a], vy = pos[3 * b + 1] - pos[3 * a + 1],
                     vz = pos[3 * b + 2] - pos[3 * a + 2];
        double ll = vx * vx;
        ll += vy * vy;
        ll += vz * vz;
        const double length = sqrt(ll);
        const double scale = length > 0 ? beta / length : 0.0;
        double *o = out + 6 * e;
        o[0] = scale * vx * vx;
        o[1] = scale * vx * vy;
        o[2] = scale * vx * vz;
        o[3] = scale * vy * vy;
        o[4] = scale * vy * vz;
        o[5] = scale * vz * vz;
    }
}

