/* The board's main loop: the outputs are already safe (Reset_Handler), so set up the
 * hardware, then one app_cycle() per 5 ms SysTick, kicking the watchdog after each. A cycle
 * that hangs stops the kicks: the IWDG resets the board into its safe state within ~25 ms. */
#include "app.h"

static struct app app;

int main(void)
{
    hal_init();
    app_init(&app, hal_now_us(), hal_reset_by_watchdog());
    uint32_t missed = 0;
    for (;;) {
        app_cycle(&app, missed);
        hal_watchdog_kick();
        missed = hal_wait_cycle();
    }
}
