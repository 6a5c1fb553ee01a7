// Run a job array over threads: job 0 on the caller's thread, the others on new threads (a job
// whose thread cannot start runs on the caller's thread instead). Shared by the C helpers of
// the CPU backend (static_rays.c) and of the SDF (line_of_sight.c).
#ifndef MJQUAD_THREAD_SPLIT_H
#define MJQUAD_THREAD_SPLIT_H

#include <pthread.h>
#include <stddef.h>

#define MJQ_MAX_THREADS 64

// work(job) returns NULL on success. jobs: njob (<= MJQ_MAX_THREADS) jobs of job_size bytes each.
// Returns nonzero when any job failed.
static int mjq_run_jobs(void* (*work)(void*), void* jobs, size_t job_size, int njob) {
  pthread_t threads[MJQ_MAX_THREADS];
  int started[MJQ_MAX_THREADS] = {0};
  char* job_bytes = (char*)jobs;
  int failed = 0;
  for (int t = 1; t < njob; t++) {
    started[t] = pthread_create(&threads[t], NULL, work, job_bytes + t * job_size) == 0;
    if (!started[t]) {
      failed |= work(job_bytes + t * job_size) != NULL;
    }
  }
  failed |= work(job_bytes) != NULL;
  for (int t = 1; t < njob; t++) {
    if (started[t]) {
      void* result = NULL;
      pthread_join(threads[t], &result);
      failed |= result != NULL;
    }
  }
  return failed;
}

#endif  // MJQUAD_THREAD_SPLIT_H
