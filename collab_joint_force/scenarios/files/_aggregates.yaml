# Rows of the report computed from several scenarios' metrics (the mean of each metric over the
# scenarios that ran), with their own targets (the controller issue's averages).
still_avg:
  title: 'Mean over the nine still surfaces'
  of: [still_soft_0.2, still_soft_0.8, still_soft_2.9, still_medium_0.2, still_medium_0.8,
       still_medium_2.9, still_stiff_0.2, still_stiff_0.8, still_stiff_2.9]
  metrics: [ss_mean_abs_ef, settle_s, overshoot]
  targets:
    ss_mean_abs_ef: {max: 0.015}
    settle_s: {max: 0.3}
  claims:
    ss_mean_abs_ef: 'ef < 0.04 Nm (5.2, Fig. 14)'
