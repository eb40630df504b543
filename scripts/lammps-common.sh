# Sourced by scripts/bench.sh (not run).

# lammps_setup DATA: LAMMPS commands that read DATA with mstz's default potential
# (Kob–Andersen, lj/smooth/linear at 2.245) and neighbour settings.
lammps_setup() {
    cat <<LMP
units lj
atom_style atomic
boundary p p p
read_data $1
mass * 1.0
pair_style lj/smooth/linear 2.245
pair_coeff 1 1 1.0 1.0
pair_coeff 1 2 1.5 0.8
pair_coeff 2 2 0.5 0.88
neighbor 0.3 bin
neigh_modify delay 0 every 1 check yes
LMP
}

# median of numbers on stdin, one per line
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
