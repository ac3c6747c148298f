/* Stub: the SimpleFOC 2.3 API main.cpp calls (declarations only; see README.md). */
#ifndef TN_STUB_SIMPLEFOC_H
#define TN_STUB_SIMPLEFOC_H
#include "SPI.h"

#define NOT_SET -12345.0f

enum class MotionControlType { torque, velocity, angle, velocity_openloop, angle_openloop };

struct PIDController {
    float P, I, D, output_ramp, limit;
};

class Sensor {
  public:
    virtual ~Sensor() {}
    virtual float getMechanicalAngle();
    virtual void update();
};

struct MagneticSensorSPIConfig_s {
    int spi_mode;
    long clock_speed;
    int bit_resolution;
    int angle_register;
    int data_start_bit;
    int command_rw_bit;
    int command_parity_bit;
};
extern MagneticSensorSPIConfig_s AS5048_SPI;

class MagneticSensorSPI : public Sensor {
  public:
    MagneticSensorSPI(MagneticSensorSPIConfig_s config, int cs);
    void init(SPIClass *spi = &SPI);
    float getMechanicalAngle() override;
    void update() override;
};

class StepperDriver {
  public:
    virtual ~StepperDriver() {}
    float voltage_power_supply;
    float voltage_limit;
    long pwm_frequency;
    virtual int init();
};

class StepperDriver4PWM : public StepperDriver {
  public:
    StepperDriver4PWM(int ph1A, int ph1B, int ph2A, int ph2B, int en1 = -1, int en2 = -1);
    int init() override;
};

class StepperMotor {
  public:
    explicit StepperMotor(int pp, float R = NOT_SET, float KV = NOT_SET, float L = NOT_SET);
    void linkSensor(Sensor *sensor);
    void linkDriver(StepperDriver *driver);
    int init();
    int initFOC();
    void loopFOC();
    void move(float target);
    void enable();
    void disable();
    MotionControlType controller;
    PIDController P_angle;
    PIDController PID_velocity;
    float velocity_limit;
    float voltage_limit;
    float feed_forward_velocity;
    float shaft_angle;
};
#endif
