# Reference values for the effect sizes of hrcstats.stats (test_effect_sizes.py). Run from this
# folder:  Rscript effect_sizes.R [DIR]
# (DIR: a folder holding lmm_real_main_blocks.csv, written by `python lmm_data.py --real DIR`;
# without it the real main study's rows are left out.)
#
# 1. rank_biserial.csv: effectsize::rank_biserial(x, y, ci, alternative) on the sets of
#    wilcox_data.csv (estimate, CI_low, CI_high).
# 2. lmm_effects.csv: lme4::lmer(dv ~ group * block + (1 | participant), REML = TRUE / FALSE)
#    on the block tables of lmm_lme4.R: confint(fit, method = "Wald", level) of the fixed
#    effects and performance::r2_nakagawa(fit) (marginal and conditional R^2).
# 3. akp_*.csv: the AKP robust d of WRS2's akp.effect (EQVAR = TRUE) with its percentile
#    bootstrap interval. WRS2 is not installable here (no CRAN), so the steps of WRS2 1.1-7's
#    akp.effect are followed one by one below: winsorized variances (winvar: var() of the
#    values pulled in to the floor(tr n) + 1-th smallest and largest), tmean = mean(x, trim =
#    tr), the constant sqrt(MASS::area(x^2 dnorm(x), qnorm(tr), qnorm(1 - tr)) + 2 qnorm(tr)^2
#    tr) (MASS::area, as WRS2 imports MASS), d = c (tm1 - tm2) / pooled winsorized SD, and
#    per resample X = sample(x, n1, TRUE), Y = sample(y, n2, TRUE), then the sorted resampled
#    d at positions L + 1 and nboot - L, L = alpha nboot / 2. The resampling indices (1-based,
#    one row per case, group and resample) are written to akp_boot_indices.csv (sample(x, n,
#    TRUE) is x[sample.int(n, n, TRUE)], checked below), so the test replays the resamples.
#    - akp_data.csv: two-group data sets drawn here (seeded, rounded);
#    - mixed designs (the two-group WRS2 examples f_hangover and f_picture, the example
#      study's blocks and, with DIR, the real main study's): the AKP d of each subject's mean
#      over the within levels and at every within level, subjects resampled within each group
#      (all their levels together).
#    At tr = 0 the d is also computed by effectsize::cohens_d (pooled SD), the same number.
suppressPackageStartupMessages({
  library(effectsize)
  library(performance)
  library(lme4)
  library(MASS)
})
args <- commandArgs(trailingOnly = TRUE)
versions <- paste0(R.version.string, "; effectsize ", packageVersion("effectsize"),
                   "; performance ", packageVersion("performance"), "; lme4 ",
                   packageVersion("lme4"), "; insight ", packageVersion("insight"), "; MASS ",
                   packageVersion("MASS"))
num <- function(v) sprintf("%.15e", v)

# ---------------------------------------------------------------- 1. rank-biserial correlation
wd <- read.csv("wilcox_data.csv")
rows <- list()
for (set in unique(wd$set)) {
  x <- wd$value[wd$set == set & wd$group == "x"]
  y <- wd$value[wd$set == set & wd$group == "y"]
  for (alt in c("two.sided", "less", "greater")) {
    for (ci in c(0.95, 0.90)) {
      rb <- rank_biserial(x, y, ci = ci, alternative = alt)
      rows[[length(rows) + 1]] <- data.frame(
        set = set, alternative = alt, ci = ci, r = num(rb$r_rank_biserial),
        ci_low = num(rb$CI_low), ci_high = num(rb$CI_high))
    }
  }
}
out <- do.call(rbind, rows)
out$versions <- versions
write.csv(out, "rank_biserial.csv", row.names = FALSE)

# ---------------------------------------------- 2. mixed model: Wald intervals, Nakagawa R^2
ctrl <- lmerControl(optimizer = "nloptwrap",
                    optCtrl = list(xtol_abs = 1e-12, ftol_abs = 1e-14, xtol_rel = 1e-12,
                                   ftol_rel = 1e-14, maxeval = 100000),
                    check.conv.singular = "ignore")
read_blocks <- function(file) read.csv(file, colClasses = c(participant = "character",
                                                            group = "character"))
sets <- list(example = read_blocks("lmm_example_blocks.csv"))
ex <- sets$example
sets$example_unbalanced <- ex[!((ex$participant == "P03" & ex$block == 6) |
                                (ex$participant == "P12" & ex$block %in% c(2, 3))), ]
if (length(args) >= 1) sets$real_main <- read_blocks(file.path(args[1],
                                                               "lmm_real_main_blocks.csv"))
rows <- list()
add <- function(...) rows[[length(rows) + 1]] <<- data.frame(...)
for (set in names(sets)) {
  d <- sets[[set]]
  d$group <- factor(d$group, levels = c("NoTL", "TL"))
  d$block <- factor(d$block)
  for (dv in c("mean_score", "mean_normalized_distance")) {
    for (reml in c(TRUE, FALSE)) {
      f <- as.formula(paste(dv, "~ group * block + (1 | participant)"))
      fit <- lmer(f, data = d, REML = reml, control = ctrl)
      fit_name <- if (reml) "REML" else "ML"
      for (level in c(0.95, 0.90)) {
        wald <- confint(fit, method = "Wald", level = level)
        wald <- wald[names(fixef(fit)), , drop = FALSE]  # the fixed effects' rows
        add(dataset = set, dv = dv, fit = fit_name, quantity = paste0("wald_low_", level),
            name = rownames(wald), value = num(wald[, 1]))
        add(dataset = set, dv = dv, fit = fit_name, quantity = paste0("wald_high_", level),
            name = rownames(wald), value = num(wald[, 2]))
      }
      r2 <- r2_nakagawa(fit)
      add(dataset = set, dv = dv, fit = fit_name, quantity = "r2_marginal", name = "",
          value = num(r2$R2_marginal))
      add(dataset = set, dv = dv, fit = fit_name, quantity = "r2_conditional", name = "",
          value = num(r2$R2_conditional))
    }
  }
}
out <- do.call(rbind, rows)
out$versions <- versions
write.csv(out, "lmm_effects.csv", row.names = FALSE)

# ------------------------------------------------------------- 3. AKP robust d (WRS2 steps)
winvar_wrs2 <- function(x, tr) {
  y <- sort(x)
  n <- length(x)
  ibot <- floor(tr * n) + 1
  itop <- n - ibot + 1
  var(pmin(pmax(x, y[ibot]), y[itop]))
}
akp_constant <- function(tr) {
  if (tr == 0) return(1)
  sqrt(area(function(z) z^2 * dnorm(z), qnorm(tr), qnorm(1 - tr)) + 2 * qnorm(tr)^2 * tr)
}
akp_d <- function(x, y, tr) {
  n1 <- length(x)
  n2 <- length(y)
  sp <- sqrt(((n1 - 1) * winvar_wrs2(x, tr) + (n2 - 1) * winvar_wrs2(y, tr)) / (n1 + n2 - 2))
  akp_constant(tr) * (mean(x, trim = tr) - mean(y, trim = tr)) / sp
}
percentile_ci <- function(boot, alpha) {
  nboot <- length(boot)
  low <- alpha * nboot / 2
  s <- sort(boot)
  c(s[low + 1], s[nboot - low])
}
# the resampling indices of one bootstrap: per resample, group 1's then group 2's
draw_indices <- function(n1, n2, nboot) {
  ix <- matrix(NA_integer_, nboot, n1)
  iy <- matrix(NA_integer_, nboot, n2)
  for (b in 1:nboot) {
    ix[b, ] <- sample.int(n1, n1, replace = TRUE)
    iy[b, ] <- sample.int(n2, n2, replace = TRUE)
  }
  list(x = ix, y = iy)
}
# sample(x, n, TRUE) draws exactly x[sample.int(n, n, TRUE)] (what akp.effect's loop does)
set.seed(1); a <- sample(c(2.5, 7, 1, 9), 4, replace = TRUE)
set.seed(1); b <- c(2.5, 7, 1, 9)[sample.int(4, 4, replace = TRUE)]
stopifnot(identical(a, b))

index_rows <- list()
record_indices <- function(case, idx) {
  for (g in c("x", "y")) {
    m <- idx[[g]]
    index_rows[[length(index_rows) + 1]] <<- data.frame(
      case = case, group = g, resample = seq_len(nrow(m)),
      indices = apply(m, 1, paste, collapse = " "))
  }
}
result_rows <- list()
akp_case <- function(case, source, xs, ys, tr, alpha, idx) {
  # xs, ys: lists of value vectors (one per estimate), all resampled with idx
  for (k in seq_along(xs)) {
    x <- xs[[k]]
    y <- ys[[k]]
    boot <- sapply(seq_len(nrow(idx$x)), function(b) akp_d(x[idx$x[b, ]], y[idx$y[b, ]], tr))
    ci <- percentile_ci(boot, alpha)
    cohen <- if (tr == 0) cohens_d(x, y, pooled_sd = TRUE)$Cohens_d else NA
    result_rows[[length(result_rows) + 1]] <<- data.frame(
      case = case, source = source[k], tr = tr, confidence = 1 - alpha, nboot = nrow(idx$x),
      d = num(akp_d(x, y, tr)), ci_low = num(ci[1]), ci_high = num(ci[2]),
      trimmed_mean1 = num(mean(x, trim = tr)), trimmed_mean2 = num(mean(y, trim = tr)),
      winsorized_var1 = num(winvar_wrs2(x, tr)), winsorized_var2 = num(winvar_wrs2(y, tr)),
      cohens_d = num(cohen), constant = num(akp_constant(tr)))
  }
}

# two independent groups, drawn here
set.seed(20261224)
two_groups <- list(
  normal_8_8 = list(x = round(rnorm(8, 0.8), 3), y = round(rnorm(8), 3)),
  heavy_12_9 = list(x = round(rt(12, 3) + 1, 3), y = round(rt(9, 3), 3)),
  ties_10_10 = list(x = sample(0:10, 10, replace = TRUE), y = sample(2:10, 10, replace = TRUE))
)
data_rows <- list()
for (name in names(two_groups)) {
  s <- two_groups[[name]]
  data_rows[[name]] <- data.frame(set = name, group = rep(c("x", "y"), c(length(s$x),
                                                                         length(s$y))),
                                  value = c(s$x, s$y))
}
write.csv(do.call(rbind, data_rows), "akp_data.csv", row.names = FALSE)
settings <- list(list(tr = 0.2, alpha = 0.05), list(tr = 0.1, alpha = 0.10),
                 list(tr = 0, alpha = 0.05))
for (name in names(two_groups)) {
  s <- two_groups[[name]]
  set.seed(2024)
  idx <- draw_indices(length(s$x), length(s$y), 200)
  record_indices(name, idx)
  for (st in settings) akp_case(name, "value", list(s$x), list(s$y), st$tr, st$alpha, idx)
}

# mixed designs: each subject's mean over the within levels, and every within level
mixed <- list(
  f_hangover = list(file = "wrs2_f_hangover.csv", id = "id", between = "group",
                    within = "block", dv = "value"),
  f_picture = list(file = "wrs2_f_picture.csv", id = "id", between = "group",
                   within = "block", dv = "value"),
  example_score = list(file = "lmm_example_blocks.csv", id = "participant", between = "group",
                       within = "block", dv = "mean_score"),
  example_distance = list(file = "lmm_example_blocks.csv", id = "participant",
                          between = "group", within = "block", dv = "mean_normalized_distance")
)
if (length(args) >= 1) {
  real <- file.path(args[1], "lmm_real_main_blocks.csv")
  mixed$real_main_score <- list(file = real, id = "participant", between = "group",
                                within = "block", dv = "mean_score")
  mixed$real_main_distance <- list(file = real, id = "participant", between = "group",
                                   within = "block", dv = "mean_normalized_distance")
}
for (name in names(mixed)) {
  m <- mixed[[name]]
  d <- read.csv(m$file, colClasses = "character")
  d$y <- as.numeric(d[[m$dv]])
  groups <- sort(unique(d[[m$between]]))
  levels <- sort(unique(d[[m$within]]))
  # wide: one row per subject (ids sorted within each group), one column per within level
  wide <- lapply(groups, function(g) {
    sub <- d[d[[m$between]] == g, ]
    ids <- sort(unique(sub[[m$id]]))
    t(sapply(ids, function(i) sapply(levels, function(l)
      sub$y[sub[[m$id]] == i & sub[[m$within]] == l])))
  })
  xs <- c(list(rowMeans(wide[[1]])), lapply(seq_along(levels), function(k) wide[[1]][, k]))
  ys <- c(list(rowMeans(wide[[2]])), lapply(seq_along(levels), function(k) wide[[2]][, k]))
  source <- c("subject_means", paste0("level_", levels))
  set.seed(2024)
  idx <- draw_indices(nrow(wide[[1]]), nrow(wide[[2]]), 200)
  record_indices(name, idx)
  akp_case(name, source, xs, ys, 0.2, 0.05, idx)
}
out <- do.call(rbind, result_rows)
out$versions <- versions
write.csv(out, "akp_effect.csv", row.names = FALSE)
write.csv(do.call(rbind, index_rows), "akp_boot_indices.csv", row.names = FALSE)
# the constant of WRS2 (MASS::area's Simpson rule) against the exact winsorized variance
exact <- sqrt((1 - 2 * 0.2) - 2 * qnorm(0.8) * dnorm(qnorm(0.8)) + 2 * qnorm(0.2)^2 * 0.2)
cat(sprintf("AKP constant at tr = 0.2: %.17g (MASS::area), %.17g (exact)\n", akp_constant(0.2),
            exact))
