/* The request table (tilenet/agent/table.py): type id → handler. What surrounds a call
 * (de-duplication, the latch check, whether and how it is answered) is the message
 * contract's, generated into tn_type_info (tn_receive.c applies it). Types not listed
 * are replies and are never executed. */
#include "tn_internal.h"

typedef struct {
    uint8_t type;
    tn_handler handle;
} tn_table_row;

static const tn_table_row table[] = {
    {TN_TYPE_ENUMERATE, handle_enumerate},
    {TN_TYPE_ASSIGN, handle_assign},
    {TN_TYPE_GET_NEIGHBOURS, handle_get_neighbours},
    {TN_TYPE_PING, handle_ping},
    {TN_TYPE_GET_INFO, handle_get_info},
    {TN_TYPE_IDENTIFY, handle_identify},
    {TN_TYPE_LINK_STATE, handle_link_state},
    {TN_TYPE_SET_POSE, handle_set_pose},
    {TN_TYPE_SET_JOINT_ANGLES, handle_set_joint_angles},
    {TN_TYPE_HOLD, handle_hold},
    {TN_TYPE_VIBRATE, handle_vibrate},
    {TN_TYPE_STAGE_POSE, handle_stage_pose},
    {TN_TYPE_COMMIT, handle_commit},
    {TN_TYPE_STOP, handle_stop},
    {TN_TYPE_EMERGENCY_STOP, handle_emergency_stop},
    {TN_TYPE_RESUME, handle_resume},
    {TN_TYPE_HEARTBEAT, handle_heartbeat},
    {TN_TYPE_GET_STATE, handle_get_state},
    {TN_TYPE_STREAM_STATE, handle_stream_state},
    {TN_TYPE_NEIGHBOUR_POSE, handle_neighbour_pose},
    {TN_TYPE_SET_CALIBRATION, handle_set_calibration},
    {TN_TYPE_GET_CALIBRATION, handle_get_calibration},
    {TN_TYPE_GET_CONFIG, handle_get_config},
    {TN_TYPE_SET_CONFIG, handle_set_config},
    {TN_TYPE_LINK_DISABLE, handle_link_disable},
    {TN_TYPE_INJECT_MOTOR_FAULT, handle_inject_motor_fault},
};

tn_handler tn_handler_of(uint8_t type)
{
    size_t i;
    for (i = 0; i < sizeof table / sizeof table[0]; ++i) {
        if (table[i].type == type) return table[i].handle;
    }
    return NULL;
}
