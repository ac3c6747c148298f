/* One tile on a Teensy 4.x: the C tile core behind SimpleFOC (three steppers in angle mode,
 * three AS5048A 14-bit encoders on SPI), four UARTs to the neighbours and USB CDC to a host.
 *
 * Ports: N, E, S, W = Serial1..Serial4 (the tile's own frame), USB = Serial. Each UART gets
 * two frames of extra receive buffer and four of transmit (docs/protocol.md §2.2). The core
 * is polled from loop(); SimpleFOC's loopFOC()/move() run every pass, the core's setpoint
 * loop at its configured rate (250 Hz) sets each motor's target and feed-forward.
 *
 * Never run on hardware yet: pins, pole pairs and supply voltage are placeholders to check
 * at bring-up (firmware/README.md lists what has and has not run).
 */
#include <Arduino.h>
#include <EEPROM.h>
#include <SPI.h>
#include <SimpleFOC.h>
#include <stdint.h>
#include <string.h>

extern "C" {
#include "tn_tile.h"
}

namespace {

constexpr uint32_t kLinkBaud = 1000000u;
constexpr size_t kRxExtra = 512u;  /* two frames */
constexpr size_t kTxExtra = 1024u; /* four frames */
constexpr int kPolePairs = 50;     /* 1.8° hybrid stepper */
constexpr float kSupplyVolts = 12.0f;
constexpr float kTwoPi = 6.28318530717958647692f;

/* Placeholder pin map: three 4-PWM stepper drivers and three encoder chip selects. */
StepperDriver4PWM drivers[3] = {StepperDriver4PWM(2, 3, 4, 5), StepperDriver4PWM(6, 7, 8, 9),
                                StepperDriver4PWM(22, 23, 24, 25)};
MagneticSensorSPI sensors[3] = {MagneticSensorSPI(AS5048_SPI, 10),
                                MagneticSensorSPI(AS5048_SPI, 37),
                                MagneticSensorSPI(AS5048_SPI, 36)};
StepperMotor motors[3] = {StepperMotor(kPolePairs), StepperMotor(kPolePairs),
                          StepperMotor(kPolePairs)};
HardwareSerial *const uarts[4] = {&Serial1, &Serial2, &Serial3, &Serial4};

uint8_t rx_memory[4][kRxExtra];
uint8_t tx_memory[4][kTxExtra];
float shaft_target[3];
tn_tile tile;

/* micros() wraps every 71.6 min; the core wants a monotonic 64-bit clock. */
uint64_t clock_high;
uint32_t clock_last;

uint64_t board_micros(void *)
{
    uint32_t now = micros();
    if (now < clock_last) clock_high += 1ull << 32;
    clock_last = now;
    return clock_high | now;
}

Stream *stream_of(uint8_t port)
{
    if (port == TN_PORT_USB) return &Serial;
    return port < 4u ? uarts[port] : nullptr;
}

bool board_write(void *, uint8_t port, const uint8_t *frame, size_t len)
{
    Stream *s = stream_of(port);
    if (s == nullptr || s->availableForWrite() < (int)len) return false; /* whole or nothing */
    return s->write(frame, len) == len;
}

size_t board_read(void *, uint8_t port, uint8_t *buf, size_t cap)
{
    Stream *s = stream_of(port);
    size_t n = 0;
    while (s != nullptr && n < cap && s->available() > 0) buf[n++] = (uint8_t)s->read();
    return n;
}

void board_motor_command(void *, const float shaft[3], const float velocity[3])
{
    for (int i = 0; i < 3; ++i) {
        shaft_target[i] = shaft[i];
        motors[i].feed_forward_velocity = velocity[i];
    }
}

/* SimpleFOC's MagneticSensorSPI does not expose the AS5048A error flag: no reading is
 * reported invalid here, and the core's jump and stall rules still apply. */
uint8_t board_encoder_read(void *, uint16_t counts[3])
{
    for (int i = 0; i < 3; ++i) {
        float turn = sensors[i].getMechanicalAngle() / kTwoPi; /* [0, 1) of a turn */
        counts[i] = (uint16_t)((uint32_t)(turn * (float)TN_ENCODER_COUNTS) % TN_ENCODER_COUNTS);
    }
    return 0u;
}

bool board_store_load(void *, uint8_t *buf, size_t len)
{
    for (size_t i = 0; i < len; ++i) buf[i] = EEPROM.read((int)i);
    return true; /* the core checks magic and CRC */
}

bool board_store_save(void *, const uint8_t *buf, size_t len)
{
    for (size_t i = 0; i < len; ++i) EEPROM.update((int)i, buf[i]);
    return true;
}

/* The status LED: Identify blinks it (docs/protocol.md, Identify). */
void board_indicator(void *, bool on)
{
    digitalWrite(LED_BUILTIN, on ? HIGH : LOW);
}

const tn_hal hal = {nullptr,          board_write,        board_read,
                    board_motor_command, board_encoder_read, board_store_load,
                    board_store_save, board_micros,      board_indicator,
                    nullptr /* no fault injection in this firmware */};

void setup_motor(int i)
{
    sensors[i].init(&SPI);
    motors[i].linkSensor(&sensors[i]);
    drivers[i].voltage_power_supply = kSupplyVolts;
    drivers[i].init();
    motors[i].linkDriver(&drivers[i]);
    motors[i].controller = MotionControlType::angle;
    motors[i].P_angle.P = 20.0f;
    motors[i].velocity_limit = 20.0f; /* rad/s; the core plans within VEL_MAX */
    motors[i].init();
    motors[i].initFOC();
    shaft_target[i] = sensors[i].getMechanicalAngle();
}

} // namespace

void setup()
{
    tn_tile_config cfg;
    tn_array_geometry geom;
    Serial.begin(0); /* USB CDC: the rate is the USB stack's */
    pinMode(LED_BUILTIN, OUTPUT);
    for (int p = 0; p < 4; ++p) {
        uarts[p]->begin(kLinkBaud);
        uarts[p]->addMemoryForRead(rx_memory[p], kRxExtra);
        uarts[p]->addMemoryForWrite(tx_memory[p], kTxExtra);
    }
    SPI.begin();
    for (int i = 0; i < 3; ++i) setup_motor(i);
    tn_tile_config_default(&cfg);
    uint32_t id[2] = {HW_OCOTP_CFG0, HW_OCOTP_CFG1};
    memcpy(cfg.unique_id, id, sizeof id);
    cfg.unique_id_len = (uint8_t)sizeof id;
    tn_array_geometry_default(&geom);
    tn_tile_init(&tile, &hal, &cfg, &geom, board_micros(nullptr));
}

void loop()
{
    for (int i = 0; i < 3; ++i) {
        motors[i].loopFOC();
        motors[i].move(shaft_target[i]);
    }
    tn_tile_poll(&tile);
}
