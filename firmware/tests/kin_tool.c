/* Line-oriented driver of the single-precision kinematics and trajectories, for the
 * Python comparison tests (tests/test_firmware_kinematics.py). One request per line:
 *
 *   I d p r                 IK (tile frame)       → "OK t1 t2 t3" | "ERR <reason>"
 *   F t1 t2 t3              FK                    → "OK d p r"
 *   S d p r                 saturation            → "OK p' t1 t2 t3 <evaluations>" | "ERR <reason>"
 *   A d p r amp             vibration amplitude   → "OK amp'"
 *   P q0x3 v0x3 q1x3 vmax amax t
 *                           plan + sample at t    → "OK duration q1 q2 q3 v1 v2 v3"
 *   L d p r d2 p2 r2 dir    α to the edge neighbour in array direction dir → "OK alpha"
 *   X me up root_known root host rows cols known nl0 nl1 nl2 nl3 dst hops limit arrival
 *                           route()               → "OK deliver forward drop"
 */
#include <stdio.h>
#include <string.h>

#include "../core/tn_kinematics.h"
#include "../core/tn_route.h"
#include "../core/tn_strain.h"
#include "../core/tn_trajectory.h"

int main(void)
{
    static char line[1024];
    tn_tile_geometry g;
    tn_tile_geometry_default(&g);
    while (fgets(line, sizeof line, stdin) != NULL) {
        float a[16], th[3];
        uint32_t evals = 0;
        uint8_t reason;
        char c = line[0];
        int n = sscanf(line + 1, "%f %f %f %f %f %f %f %f %f %f %f %f", &a[0], &a[1], &a[2],
                       &a[3], &a[4], &a[5], &a[6], &a[7], &a[8], &a[9], &a[10], &a[11]);
        if (c == 'I' && n == 3) {
            reason = tn_joint_angles_from_pose(&g, a[0], a[1], a[2], th, 0);
            if (reason == TN_IK_OK) {
                printf("OK %.9g %.9g %.9g\n", (double)th[0], (double)th[1], (double)th[2]);
            } else {
                printf("ERR %u\n", reason);
            }
        } else if (c == 'F' && n == 3) {
            float d, p, r;
            tn_pose_from_joint_angles(&g, a, &d, &p, &r);
            printf("OK %.9g %.9g %.9g\n", (double)d, (double)p, (double)r);
        } else if (c == 'S' && n == 3) {
            float phi;
            reason = tn_saturate_pose(&g, a[0], a[1], a[2], &phi, th, &evals);
            if (reason == TN_IK_OK) {
                printf("OK %.9g %.9g %.9g %.9g %u\n", (double)phi, (double)th[0], (double)th[1],
                       (double)th[2], evals);
            } else {
                printf("ERR %u\n", reason);
            }
        } else if (c == 'A' && n == 4) {
            printf("OK %.9g\n", (double)tn_vibration_amplitude(&g, a[0], a[1], a[2], a[3]));
        } else if (c == 'P' && n == 12) {
            tn_trajectory tr;
            float q[3], v[3];
            float t;
            if (sscanf(strrchr(line, ' ') + 1, "%f", &t) != 1 ||
                !tn_plan_move(&tr, a, a + 3, a + 6, a[9], a[10])) {
                printf("ERR plan\n");
            } else {
                tn_trajectory_sample(&tr, t, q, v);
                printf("OK %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", (double)tr.duration,
                       (double)q[0], (double)q[1], (double)q[2], (double)v[0], (double)v[1],
                       (double)v[2]);
            }
        } else if (c == 'L' && n == 7) {
            tn_array_geometry ag;
            tn_array_geometry_default(&ag);
            printf("OK %.9g\n", (double)tn_edge_alpha(&ag, a, a + 3, (uint8_t)a[6]));
        } else if (c == 'X') {
            unsigned v[16];
            tn_route_context ctx;
            tn_route_decision d;
            if (sscanf(line + 1, "%u %u %u %u %u %u %u %u %u %u %u %u %u %u %u %u", &v[0], &v[1],
                       &v[2], &v[3], &v[4], &v[5], &v[6], &v[7], &v[8], &v[9], &v[10], &v[11],
                       &v[12], &v[13], &v[14], &v[15]) != 16) {
                printf("ERR route\n");
                fflush(stdout);
                continue;
            }
            ctx.me = (uint16_t)v[0];
            ctx.links_up = (uint8_t)v[1];
            ctx.root_known = v[2] != 0;
            ctx.root = (uint16_t)v[3];
            ctx.host_attached = v[4] != 0;
            ctx.rows = (uint8_t)v[5];
            ctx.cols = (uint8_t)v[6];
            ctx.neighbour_known = (uint8_t)v[7];
            ctx.neighbour_links[0] = (uint8_t)v[8];
            ctx.neighbour_links[1] = (uint8_t)v[9];
            ctx.neighbour_links[2] = (uint8_t)v[10];
            ctx.neighbour_links[3] = (uint8_t)v[11];
            d = tn_route(&ctx, (uint16_t)v[12], (uint8_t)v[13], (uint8_t)v[14], (uint8_t)v[15]);
            printf("OK %u %u %u\n", d.deliver ? 1u : 0u, d.forward, d.drop);
        } else {
            printf("ERR command\n");
        }
        fflush(stdout);
    }
    return 0;
}
